"""Height files a user brings: every unusable one is refused naming the file and what is wrong."""
import json

import numpy as np
import pytest

from ctramp_sim.terrain import load_terrain
from ctramp_sim.terrain_files import TerrainFileError, read_heights


def write(tmp_path, name, array, sidecar):
    path = tmp_path / f"{name}.npy"
    np.save(path, array)
    if sidecar is not None:
        (tmp_path / f"{name}.json").write_text(sidecar if isinstance(sidecar, str) else json.dumps(sidecar))
    return path


GOOD = np.random.default_rng(0).uniform(0.0, 0.3, (64, 64)).astype(np.float32)


@pytest.mark.parametrize("name, array, sidecar, problem", [
    ("cube", np.zeros((3, 16, 16), np.float32), {"resolution_m": 0.1}, r"wrong shape \(3, 16, 16\): need a 2-D"),
    ("line", np.zeros((1, 16), np.float32), {"resolution_m": 0.1}, r"wrong shape \(1, 16\): need at least 2"),
    ("voids", np.where(np.eye(64, dtype=bool), np.nan, GOOD), {"resolution_m": 0.1},
     "64 of 4096 heights are NaN or infinite"),
    ("millimetres", GOOD * 1000, {"resolution_m": 0.1}, r"heights span .* m over a 6\.4 m extent: not metres"),
    ("nodata", np.where(np.eye(64, dtype=bool), -9999.0, GOOD), {"resolution_m": 0.1}, "no-data value"),
    ("degrees", GOOD, {"resolution_m": 8.3e-5}, "resolution_m 8.3e-05 is not metres per cell"),
    ("nosidecar", GOOD, None, r"resolution unknown: write a sidecar nosidecar\.json"),
    ("badsidecar", GOOD, "{resolution", r"badsidecar\.json: unreadable sidecar"),
    ("textres", GOOD, {"resolution_m": "fine"}, "resolution_m must be a number"),
    ("words", np.array([["a", "b"], ["c", "d"]]), {"resolution_m": 0.1}, "heights must be numbers"),
])
def test_bad_files_name_the_file_and_the_problem(tmp_path, name, array, sidecar, problem):
    path = write(tmp_path, name, array, sidecar)
    with pytest.raises(TerrainFileError, match=problem) as exc:
        load_terrain(path)
    assert str(exc.value).startswith(str(tmp_path / name) + ".")     # the .npy, or its .json sidecar


def test_unreadable_files_are_os_errors_naming_them(tmp_path):
    with pytest.raises(OSError, match="missing.npy: no such file"):
        read_heights(tmp_path / "missing.npy")
    (tmp_path / "junk.npy").write_bytes(b"not an array")
    (tmp_path / "junk.json").write_text('{"resolution_m": 0.1}')
    with pytest.raises(TerrainFileError, match=r"junk\.npy: not a readable \.npy"):
        read_heights(tmp_path / "junk.npy")
    (tmp_path / "photo.png").write_bytes(b"\x89PNG but not really")
    (tmp_path / "photo.json").write_text('{"resolution_m": 0.1, "height_scale_m": 0.001}')
    with pytest.raises(OSError, match=r"photo\.png: could not read image"):
        read_heights(tmp_path / "photo.png")


def test_good_file_reads_back(tmp_path):
    heights, res, meta = read_heights(write(tmp_path, "good", GOOD, {"resolution_m": 0.1}))
    np.testing.assert_array_equal(heights, GOOD)
    assert res == 0.1 and meta == {"resolution_m": 0.1}
