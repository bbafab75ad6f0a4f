"""Safe handling of what a demo user uploads: a rig as a zip, or images plus a horizontal FOV.

Everything lands in the session's own upload folder and nowhere else:

- only ``.zip``, ``.jpg``/``.jpeg`` and ``.png`` files are taken, checked by name *and* by their
  first bytes; each upload is at most :data:`MAX_UPLOAD_BYTES`;
- a zip is unpacked member by member: absolute names, drive letters, ``..`` parts, symlinks and
  other special entries are refused (the whole upload, with a message naming the entry), as are
  more than :data:`MAX_FILES` files, more than :data:`MAX_UNPACKED_BYTES` unpacked, and members
  that are not JSON or images; every target path is resolved and checked to lie inside the folder;
- a zip must hold a ``rig.json`` (image paths relative to it, checked to stay inside the folder);
  a ``partners.json`` next to it is registered too;
- loose images with a FOV become a ``rig.json`` (K from the FOV, order by file name).

The files found are registered in the session's :class:`~chatstitch.graph.context.FileRegistry`
(the graph's allow-list), so the conversation can name them; nothing else becomes reachable.
"""

from __future__ import annotations

import re
import shutil
import stat
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from chatstitch.errors import InputError

MAX_UPLOAD_BYTES = 50 * 1024 * 1024
MAX_UNPACKED_BYTES = 200 * 1024 * 1024
MAX_FILES = 64
IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png"}
ZIP_MEMBER_SUFFIXES = IMAGE_SUFFIXES | {".json"}
IGNORED_MEMBERS = re.compile(r"(^|/)(__MACOSX/|\.DS_Store$|Thumbs\.db$)")
MAGIC = {
    ".zip": (b"PK\x03\x04", b"PK\x05\x06"),
    ".png": (b"\x89PNG\r\n\x1a\n",),
    ".jpg": (b"\xff\xd8\xff",),
    ".jpeg": (b"\xff\xd8\xff",),
}


class UploadError(InputError):
    """An upload refused; the message says why in plain words."""


@dataclass
class UploadResult:
    folder: Path
    rig: Path
    partners: Path | None = None
    files: list[Path] = field(default_factory=list)
    rig_id: str = ""
    partners_id: str | None = None

    def summary(self) -> str:
        images = [f for f in self.files if f.suffix.lower() in IMAGE_SUFFIXES]
        text = f"rig '{self.rig_id}' ({len(images)} images)"
        if self.partners_id:
            text += f" and partners '{self.partners_id}'"
        return text


def _check_file(path: Path, max_bytes: int) -> str:
    """The upload's suffix, after checking type (name and first bytes) and size."""
    name = path.name
    suffix = path.suffix.lower()
    if suffix not in MAGIC:
        raise UploadError(f"{name}: only .zip, .jpg, .jpeg and .png files can be uploaded")
    if not path.is_file() or path.is_symlink():
        raise UploadError(f"{name}: not a regular file")
    size = path.stat().st_size
    if size > max_bytes:
        raise UploadError(
            f"{name}: {size / 1e6:.1f} MB is too large (at most {max_bytes / 1e6:.0f} MB per upload)"
        )
    with open(path, "rb") as handle:
        head = handle.read(8)
    if not any(head.startswith(magic) for magic in MAGIC[suffix]):
        raise UploadError(f"{name}: the content is not a {suffix[1:].upper()} file")
    return suffix


def _inside(folder: Path, target: Path) -> bool:
    try:
        target.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


def _member_path(info: zipfile.ZipInfo) -> PurePosixPath:
    """The member's relative path, or an UploadError for anything that could leave the folder."""
    raw = info.filename
    name = raw.replace("\\", "/")
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        raise UploadError(f"zip entry {raw!r} is a symbolic link; links are not accepted")
    if stat.S_IFMT(mode) not in (0, stat.S_IFREG, stat.S_IFDIR):
        raise UploadError(f"zip entry {raw!r} is not a plain file")
    if name.startswith("/") or re.match(r"^[A-Za-z]:", name):
        raise UploadError(f"zip entry {raw!r} has an absolute path; only relative paths are accepted")
    parts = PurePosixPath(name).parts
    if ".." in parts:
        raise UploadError(f"zip entry {raw!r} points outside its folder ('..'); refused")
    if "\x00" in name or not parts:
        raise UploadError(f"zip entry {raw!r} has an invalid name")
    return PurePosixPath(*parts)


def safe_extract_zip(
    archive: Path, folder: Path, max_files: int = MAX_FILES, max_bytes: int = MAX_UNPACKED_BYTES
) -> list[Path]:
    """Unpack ``archive`` into ``folder`` after checking every entry first; the files written."""
    try:
        handle = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as error:
        raise UploadError(f"{archive.name}: not a readable zip file ({error})") from None
    with handle:
        members: list[tuple[zipfile.ZipInfo, PurePosixPath]] = []
        total = 0
        for info in handle.infolist():
            relative = _member_path(info)  # checks every entry, directories included
            if info.is_dir() or IGNORED_MEMBERS.search(info.filename):
                continue
            if relative.suffix.lower() not in ZIP_MEMBER_SUFFIXES:
                raise UploadError(
                    f"zip entry {info.filename!r}: only rig/partners JSON and .jpg/.png images are accepted"
                )
            if info.flag_bits & 0x1:
                raise UploadError(f"zip entry {info.filename!r} is encrypted")
            members.append((info, relative))
            total += info.file_size
            if len(members) > max_files:
                raise UploadError(f"{archive.name}: more than {max_files} files; upload a smaller rig")
            if total > max_bytes:
                raise UploadError(
                    f"{archive.name}: unpacks to more than {max_bytes / 1e6:.0f} MB; upload a smaller rig"
                )
        written: list[Path] = []
        budget = max_bytes
        for info, relative in members:
            target = folder.joinpath(*relative.parts)
            if not _inside(folder, target):
                raise UploadError(f"zip entry {info.filename!r} points outside its folder; refused")
            target.parent.mkdir(parents=True, exist_ok=True)
            if not _inside(folder, target.parent):
                raise UploadError(f"zip entry {info.filename!r} points outside its folder; refused")
            with handle.open(info) as source, open(target, "xb") as sink:
                while chunk := source.read(1 << 20):
                    budget -= len(chunk)
                    if budget < 0:  # the sizes in the zip's directory lied
                        raise UploadError(f"{archive.name}: unpacks to more than {max_bytes / 1e6:.0f} MB")
                    sink.write(chunk)
            written.append(target)
    return written


def _find_one(files: list[Path], name: str) -> Path | None:
    found = sorted((f for f in files if f.name.lower() == name), key=lambda p: (len(p.parts), str(p)))
    return found[0] if found else None


def _check_rig_images(rig_path: Path, folder: Path) -> None:
    from chatstitch.stitching.rig import load_rig

    rig = load_rig(rig_path)
    for camera in rig.cameras:
        image = rig.image_path(camera)
        if not _inside(folder, image):
            raise UploadError(
                f"rig.json: camera {camera.name!r} image {camera.image!r} lies outside the upload"
            )
        if not image.is_file():
            raise UploadError(f"rig.json: camera {camera.name!r} image {camera.image!r} is not in the zip")


def handle_upload(
    paths: list[str | Path],
    folder: str | Path,
    registry=None,
    fov_deg: float | None = None,
    *,
    max_bytes: int = MAX_UPLOAD_BYTES,
    max_files: int = MAX_FILES,
) -> UploadResult:
    """Check, unpack and register an upload into the new folder ``folder`` (removed again on refusal).

    ``paths``: one ``.zip`` (a rig with ``rig.json``), or two or more images (with ``fov_deg``).
    ``registry``: a :class:`FileRegistry` to add the rig (and partners) to.
    """
    folder = Path(folder)
    items = [Path(p) for p in paths or []]
    if not items:
        raise UploadError("nothing was uploaded")
    if folder.exists():
        raise UploadError(f"{folder.name}: upload folder already exists")
    suffixes = [_check_file(p, max_bytes) for p in items]
    if sum(p.stat().st_size for p in items) > max_bytes:
        raise UploadError(f"the upload is larger than {max_bytes / 1e6:.0f} MB in all")
    folder.mkdir(parents=True)
    try:
        if ".zip" in suffixes:
            if len(items) != 1:
                raise UploadError("upload one zip on its own (a rig.json with its images), or only images")
            files = safe_extract_zip(items[0], folder, max_files=max_files)
            rig = _find_one(files, "rig.json")
            if rig is None:
                raise UploadError(f"{items[0].name}: no rig.json in the zip (see README: Rig file)")
            _check_rig_images(rig, folder)
            partners = rig.parent / "partners.json"
            partners = partners if partners in files else None
        else:
            if fov_deg is None:
                raise UploadError("images need a horizontal field of view (FOV, degrees) to make a rig")
            if len(items) < 2:
                raise UploadError("upload at least two images (left to right by file name), or a rig zip")
            if len(items) > max_files:
                raise UploadError(f"at most {max_files} images per upload")
            from chatstitch.stitching.rig import rig_from_folder, write_rig

            images = folder / "images"
            images.mkdir()
            files = []
            for item in items:
                name = re.sub(r"[^A-Za-z0-9._-]+", "_", item.name).lstrip(".") or "image"
                target = images / name
                if target.exists():
                    raise UploadError(f"{item.name}: two images with the same name")
                shutil.copyfile(item, target)
                files.append(target)
            made = rig_from_folder(images, float(fov_deg))
            rig = folder / "rig.json"
            made = made.model_copy(
                update={
                    "cameras": [c.model_copy(update={"image": f"images/{c.image}"}) for c in made.cameras],
                    "name": folder.name,
                }
            )
            write_rig(made, rig)
            files.append(rig)
            partners = None
        result = UploadResult(folder=folder, rig=rig, partners=partners, files=files)
        if registry is not None:
            result.rig_id = registry.add(rig, "rig").id
            if partners is not None:
                result.partners_id = registry.add(partners, "partners").id
        return result
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
