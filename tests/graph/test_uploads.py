"""Uploads: size and type limits, zip entries that would leave the session folder, good rigs."""

import json
import os
import shutil
import stat
import zipfile
from pathlib import Path

import pytest

from chatstitch.graph.context import FileRegistry
from chatstitch.graph.uploads import UploadError, handle_upload, safe_extract_zip

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "street"


def everything(root: Path) -> set[Path]:
    return {p for p in root.rglob("*")}


@pytest.fixture
def area(tmp_path):
    """(session folder parent, a sibling folder that must stay untouched)."""
    session = tmp_path / "session"
    session.mkdir()
    outside = tmp_path / "outside"
    outside.mkdir()
    return session, outside


def sample_zip(path: Path, extra: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        archive.write(SAMPLE / "rig.json", "street/rig.json")
        archive.write(SAMPLE / "partners.json", "street/partners.json")
        for image in sorted((SAMPLE / "images").iterdir()):
            archive.write(image, f"street/images/{image.name}")
        for name, data in (extra or {}).items():
            archive.writestr(name, data)
    return path


def test_good_zip_is_unpacked_and_registered(area, tmp_path):
    session, _ = area
    registry = FileRegistry.with_samples()
    result = handle_upload([sample_zip(tmp_path / "rig.zip")], session / "up-1", registry)
    assert result.rig == session / "up-1" / "street" / "rig.json"
    assert result.rig_id in registry.ids("rig") and result.partners_id in registry.ids("partners")
    assert registry.get(result.rig_id, "rig").path == str(result.rig.resolve())
    assert all(p.resolve().is_relative_to(session.resolve()) for p in result.files)


def test_images_with_fov_make_a_rig(area):
    session, _ = area
    registry = FileRegistry()
    images = sorted((SAMPLE / "images").iterdir())[:3]
    result = handle_upload(images, session / "up-1", registry, fov_deg=70)
    rig = json.loads(result.rig.read_text())
    assert [c["image"] for c in rig["cameras"]] == [f"images/{p.name}" for p in images]
    assert result.rig_id in registry.ids("rig")
    with pytest.raises(UploadError, match="field of view"):
        handle_upload(images, session / "up-2", registry)
    assert not (session / "up-2").exists()


def test_oversize_is_refused(area, tmp_path):
    session, outside = area
    big = sample_zip(tmp_path / "rig.zip")
    with pytest.raises(UploadError, match="too large"):
        handle_upload([big], session / "up-1", max_bytes=1000)
    assert not (session / "up-1").exists()


def test_wrong_type_is_refused(area, tmp_path):
    session, _ = area
    script = tmp_path / "evil.sh"
    script.write_text("#!/bin/sh\n")
    with pytest.raises(UploadError, match="only .zip, .jpg"):
        handle_upload([script], session / "up-1")
    fake = tmp_path / "fake.png"
    fake.write_text("not a png")
    with pytest.raises(UploadError, match="not a PNG"):
        handle_upload([fake, fake], session / "up-1", fov_deg=70)
    inner = sample_zip(tmp_path / "rig.zip", {"street/run.exe": b"MZ"})
    with pytest.raises(UploadError, match="only rig/partners JSON"):
        handle_upload([inner], session / "up-1")
    assert list(session.iterdir()) == []


@pytest.mark.parametrize(
    "name, message",
    [
        ("../outside/pwned.png", "outside its folder"),
        ("street/../../outside/pwned.png", "outside its folder"),
        ("/tmp/pwned.png", "absolute path"),
        ("C:/pwned.png", "absolute path"),
        ("..\\outside\\pwned.png", "outside its folder"),
    ],
)
def test_escaping_zip_entries_are_refused(area, tmp_path, name, message):
    session, outside = area
    before = everything(tmp_path)
    archive = sample_zip(tmp_path / "rig.zip", {name: b"\x89PNG\r\n\x1a\n"})
    before.add(archive)
    with pytest.raises(UploadError, match=message):
        handle_upload([archive], session / "up-1")
    assert everything(tmp_path) == before, "nothing written anywhere"
    assert not Path("/tmp/pwned.png").exists()


def test_symlink_entry_is_refused(area, tmp_path):
    session, outside = area
    archive = sample_zip(tmp_path / "rig.zip")
    with zipfile.ZipFile(archive, "a") as handle:
        info = zipfile.ZipInfo("street/images/link.png")
        info.create_system = 3
        info.external_attr = (stat.S_IFLNK | 0o777) << 16
        handle.writestr(info, "/etc/passwd")
    with pytest.raises(UploadError, match="symbolic link"):
        handle_upload([archive], session / "up-1")
    assert not (session / "up-1").exists()


def test_symlinked_upload_is_refused(area, tmp_path):
    session, _ = area
    link = tmp_path / "link.zip"
    os.symlink(sample_zip(tmp_path / "rig.zip"), link)
    with pytest.raises(UploadError, match="not a regular file"):
        handle_upload([link], session / "up-1")


def test_too_many_files_and_zip_bombs(area, tmp_path):
    session, _ = area
    many = tmp_path / "many.zip"
    with zipfile.ZipFile(many, "w") as handle:
        for i in range(10):
            handle.writestr(f"{i}.png", b"\x89PNG\r\n\x1a\n")
    with pytest.raises(UploadError, match="more than 5 files"):
        safe_extract_zip(many, session, max_files=5)
    bomb = tmp_path / "bomb.zip"
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED) as handle:
        handle.writestr("big.png", b"\0" * 2_000_000)
    with pytest.raises(UploadError, match="unpacks to more than"):
        safe_extract_zip(bomb, session, max_bytes=1_000_000)
    assert list(session.iterdir()) == []


def test_rig_images_must_stay_inside(area, tmp_path):
    session, _ = area
    rig = json.loads((SAMPLE / "rig.json").read_text())
    rig["cameras"][0]["image"] = "../../../etc/passwd"
    archive = sample_zip(tmp_path / "rig.zip")
    with zipfile.ZipFile(archive, "w") as handle:
        handle.writestr("rig.json", json.dumps(rig))
    with pytest.raises(UploadError, match="outside the upload"):
        handle_upload([archive], session / "up-1")
    assert not (session / "up-1").exists()


def test_zip_without_rig_is_refused(area, tmp_path):
    session, _ = area
    archive = tmp_path / "images.zip"
    with zipfile.ZipFile(archive, "w") as handle:
        handle.write(next((SAMPLE / "images").iterdir()), "a.png")
    with pytest.raises(UploadError, match="no rig.json"):
        handle_upload([archive], session / "up-1")
    shutil.rmtree(session)
