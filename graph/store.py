"""Content-addressed artifact files: images and panoramas live on disk, never in a checkpoint.

Layout under the store's root::

    blobs/ab/abcdef...0123.png      any file, named by the SHA-256 of its bytes
    panoramas/<key>/                a saved Panorama (the stitch contract files), named by the
                                    SHA-256 of everything that determines it (method, rig JSON,
                                    the bytes of every input image): the same inputs, the same
                                    folder, so a second stitch of the same rig is a load.

Writes are atomic (temporary name, then rename), so a killed process never leaves a half file
under a content name. Loaded panoramas are kept in a small per-process cache.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import threading
from collections import OrderedDict
from pathlib import Path

import numpy as np

from chatstitch.errors import InputError

CACHE_SIZE = 4
_cache: OrderedDict[tuple[str, str], object] = OrderedDict()
_cache_lock = threading.Lock()


def digest(*parts: bytes | str) -> str:
    """SHA-256 hex of the parts (each length-prefixed, so ('ab', 'c') != ('a', 'bc'))."""
    sha = hashlib.sha256()
    for part in parts:
        data = part.encode("utf-8") if isinstance(part, str) else part
        sha.update(len(data).to_bytes(8, "little"))
        sha.update(data)
    return sha.hexdigest()


def file_digest(path: str | Path) -> str:
    sha = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            sha.update(chunk)
    return sha.hexdigest()


class ArtifactStore:
    """A folder of content-addressed artifacts."""

    def __init__(self, root: str | Path):
        self.root = Path(root).expanduser().resolve()

    def __repr__(self) -> str:
        return f"ArtifactStore({str(self.root)!r})"

    # ------------------------------------------------------------------ blobs
    def blob_path(self, hexdigest: str, suffix: str) -> Path:
        return self.root / "blobs" / hexdigest[:2] / f"{hexdigest}{suffix}"

    def put_bytes(self, data: bytes, suffix: str) -> Path:
        """Store bytes under their SHA-256; returns the path (an existing equal file is reused)."""
        path = self.blob_path(hashlib.sha256(data).hexdigest(), suffix)
        if path.is_file():
            return path
        return _write_atomic(path, data)

    def put_image(self, image: np.ndarray, suffix: str = ".png") -> Path:
        """Encode an (H, W, 3) uint8 BGR image and store it."""
        import cv2

        params = [cv2.IMWRITE_PNG_COMPRESSION, 3] if suffix == ".png" else [cv2.IMWRITE_JPEG_QUALITY, 92]
        ok, encoded = cv2.imencode(suffix, image, params)
        if not ok:
            raise InputError(f"could not encode an image as {suffix}")
        return self.put_bytes(encoded.tobytes(), suffix)

    # ------------------------------------------------------------------ derived artifacts by key
    def keyed_path(self, kind: str, key: str, suffix: str = "") -> Path:
        """Where a derived artifact named by the digest of its inputs lives (``kind/key.suffix``)."""
        return self.root / kind / f"{key}{suffix}"

    def put_keyed(self, kind: str, key: str, suffix: str, data: bytes) -> Path:
        path = self.keyed_path(kind, key, suffix)
        if path.is_file():
            return path
        return _write_atomic(path, data)

    # ------------------------------------------------------------------ panoramas
    def panorama_dir(self, key: str) -> Path:
        return self.root / "panoramas" / key

    def has_panorama(self, key: str) -> bool:
        folder = self.panorama_dir(key)
        return (folder / "report.json").is_file() and (folder / "panorama.npz").is_file()

    def save_panorama(self, key: str, panorama) -> Path:
        folder = self.panorama_dir(key)
        if not self.has_panorama(key):
            panorama.save(folder)
        self._remember(key, panorama)
        return folder

    def load_panorama(self, key: str):
        """The Panorama stored under ``key`` (from the process cache when it was used recently)."""
        from chatstitch.stitching.panorama import Panorama

        with _cache_lock:
            cached = _cache.get((str(self.root), key))
            if cached is not None:
                _cache.move_to_end((str(self.root), key))
                return cached
        if not self.has_panorama(key):
            raise InputError(
                f"the stitched panorama {key[:12]} is no longer in {self.root}; stitch the rig again"
            )
        panorama = Panorama.load(self.panorama_dir(key))
        self._remember(key, panorama)
        return panorama

    def _remember(self, key: str, panorama) -> None:
        with _cache_lock:
            _cache[(str(self.root), key)] = panorama
            _cache.move_to_end((str(self.root), key))
            while len(_cache) > CACHE_SIZE:
                _cache.popitem(last=False)


def forget_cached_panoramas() -> None:
    """Empty the per-process panorama cache (tests use it to prove a restart reads from disk)."""
    with _cache_lock:
        _cache.clear()


def _write_atomic(path: Path, data: bytes) -> Path:
    """Write through a temporary file in the same folder, then rename: no half-written artifact."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
