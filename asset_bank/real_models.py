"""The two real (not procedural) models of the bundled bank, and how their files were made.

- ``meshes/jeep1.glb``: a byte-for-byte copy of ``shared/data/assets/jeep1.glb``
  ("Jeep1" by Psionic, 2002).
- ``meshes/cesium_milk_truck.glb``: ``shared/data/assets/cesium_milk_truck.glb`` (Cesium Milk
  Truck, CC-BY 4.0, (c) Cesium) with one change, the placement of its two wheel axles
  (:func:`fix_milk_truck_wheels`); the binary chunk (geometry, texture) is untouched.

Why the wheel fix: in the shared GLB each axle node's matrix is ``R @ T`` (its 10-degree spin
``R`` applied to its translation ``T``) instead of ``T @ R``: the front axle sits 0.26 m into the
ground and the rear one floats 0.23 m up. Undoing the rotation of the translation
(``t <- R^T t``) puts both axle centres at ``y = 0.4277`` = the wheel radius, i.e. both wheels
stand on ``y = 0``, the floor of the body, at ``x = +1.432`` and ``x = -1.352``, as in the
original glTF sample. ``python -m chatstitch.asset_bank.real_models SRC_DIR`` redoes both files.

How the axes were determined (``trimesh.load`` + extents + a side-view wire plot):

- jeep1: bounds x [-5.53, 5.53], y [-0.01, 7.63], z [-8.54, 8.11] (extents 11.06, 7.64, 16.65):
  y is up (the wheels' lowest points are at y = 0, the roll bar is at the top); z is the long
  axis. The hood (y up to 5.4), the windshield frame and the steering wheel are at z < 0 and
  the open tub with seats, roll bar and a taller rear deck at z > 0, so the front is -z:
  forward ``-z``, up ``+y``. The wheels stick out of the body (body half-width 4.4, wheel faces
  at 5.53), so the model is wide for its length: at 4.0 m long it is 2.66 m wide over the
  wheels (2.13 m body) and 1.84 m high.
- cesium_milk_truck: extents x 4.87, y 2.58 (after the wheel fix), z 2.79: y is up (wheels
  on y = 0), x is long. The cab (slanted windshield at x = 1.3..1.6, hood down to y = 1.25 at
  x = 2.3, mirrors at x = 1.5) is at +x, the tall cargo box at x < 0.3: forward ``+x``, up
  ``+y``. glTF is metres and the model is authored at a real size: 4.87 m long, a 2.2 m body
  (2.79 m over the mirrors) and 2.58 m high; the bank keeps that scale.
"""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

import numpy as np

JEEP_FILE = "jeep1.glb"
MILK_TRUCK_FILE = "cesium_milk_truck.glb"
_WHEEL_NODES = ("Geometry-mesh001Node", "meshInst962Node")


def _split_glb(data: bytes) -> tuple[dict, bytes]:
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != b"glTF" or version != 2 or length != len(data):
        raise ValueError("not a GLB 2.0 file")
    json_len, json_type = struct.unpack_from("<I4s", data, 12)
    if json_type != b"JSON":
        raise ValueError("first GLB chunk is not JSON")
    gltf = json.loads(data[20 : 20 + json_len])
    return gltf, data[20 + json_len :]


def _join_glb(gltf: dict, rest: bytes) -> bytes:
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text + rest
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def fix_milk_truck_wheels(data: bytes) -> bytes:
    """The milk truck GLB with its axle nodes' translations un-rotated (see the module doc)."""
    gltf, rest = _split_glb(data)
    fixed = 0
    for node in gltf.get("nodes", []):
        if node.get("name") in _WHEEL_NODES and "matrix" in node:
            matrix = np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T  # column-major
            matrix[:3, 3] = matrix[:3, :3].T @ matrix[:3, 3]
            node["matrix"] = [float(v) for v in matrix.T.reshape(-1)]
            fixed += 1
    if fixed != len(_WHEEL_NODES):
        raise ValueError(f"expected {len(_WHEEL_NODES)} wheel nodes, found {fixed}")
    return _join_glb(gltf, rest)


def import_real_models(src_dir: str | Path, out_dir: str | Path) -> dict[str, Path]:
    """Write the bank's copies of the two real models from ``src_dir`` into ``out_dir``."""
    src, out = Path(src_dir), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / JEEP_FILE).write_bytes((src / JEEP_FILE).read_bytes())
    (out / MILK_TRUCK_FILE).write_bytes(fix_milk_truck_wheels((src / MILK_TRUCK_FILE).read_bytes()))
    return {"jeep1": out / JEEP_FILE, "cesium_milk_truck": out / MILK_TRUCK_FILE}


if __name__ == "__main__":
    source = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parents[2] / "shared/data/assets"
    for asset_id, path in import_real_models(source, Path(__file__).parent / "meshes").items():
        print(f"{asset_id}: {path} ({path.stat().st_size} bytes)")
