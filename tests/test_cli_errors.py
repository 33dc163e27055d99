"""``gpd candidates`` run as a real process: every bad input exits 2 with one line on stderr that
names the file or the option, no traceback and no output file; an empty workspace is not an error;
a good run writes the grasp JSON."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gpd.io.pcd import write_pcd

REPO = Path(__file__).resolve().parents[1]
GRASP_KEYS = {"position", "approach", "binormal", "axis", "pose", "width", "score", "antipodal", "sample"}
TOP_KEYS = {"frame", "convention", "units", "grasps", "timing_s", "config", "message", "clouds", "seed"}


def run_gpd(cwd, *args, exe=None, timeout=120):
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cmd = [exe] if exe else [sys.executable, "-m", "gpd.cli"]
    return subprocess.run([*cmd, "candidates", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def two_planes(n=3000, seed=0):
    """Points on two parallel 10 cm squares 4 cm apart (z = 0.50 and 0.54 m), camera at the origin."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-0.05, 0.05, size=(n, 2))
    z = np.where(np.arange(n) < n // 2, 0.50, 0.54)
    return np.column_stack([xy, z])


def _write_planes(d):
    np.savez(d / "planes.npz", points=two_planes())
    return "planes.npz"


def _binary_pcd(d, name, xyz):
    xyz = np.asarray(xyz, dtype=np.float32)
    write_pcd(str(d / name), {"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2]}, len(xyz), 1, data="binary")


def _truncated(d):
    _binary_pcd(d, "cut.pcd", two_planes(500))
    raw = (d / "cut.pcd").read_bytes()
    (d / "cut.pcd").write_bytes(raw[:len(raw) // 2])
    return ["cut.pcd"], "cut.pcd"


def _truncated_compressed(d):
    xyz = two_planes(500).astype(np.float32)
    write_pcd(str(d / "cutz.pcd"), {"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2]}, 500, 1,
              data="binary_compressed")
    raw = (d / "cutz.pcd").read_bytes()
    (d / "cutz.pcd").write_bytes(raw[:len(raw) // 2])
    return ["cutz.pcd"], "cutz.pcd"


def _all_nan(d):
    _binary_pcd(d, "nan.pcd", np.full((100, 3), np.nan))
    return ["nan.pcd"], "nan.pcd"


def _write(name, content):
    def setup(d):
        (d / name).write_bytes(content)
        return [name], name
    return setup


def _with_planes(*args, name):
    def setup(d):
        return [_write_planes(d), *args], name
    return setup


ERROR_CASES = {
    "missing file": (lambda d: (["missing.pcd"], "missing.pcd")),
    "empty file": _write("empty.pcd", b""),
    "truncated binary PCD": _truncated,
    "truncated compressed PCD": _truncated_compressed,
    "malformed PCD": _write("garbage.pcd", b"\x00\x01 this is not a header\nnor this\n" * 5),
    "bad VIEWPOINT": _write("vp.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nVIEWPOINT a b c d e f g\n"
                                      b"DATA ascii\n1 2 3\n"),
    "unknown extension": _write("cloud.xyz", b"0 0 1\n0 1 1\n"),
    "not a zip NPZ": _write("cloud.npz", b"PK\x03\x04" + b"broken" * 30),
    "all-NaN cloud": _all_nan,
    "NaN camera": _with_planes("--camera", "nan", "0", "0", name="--camera"),
    "negative voxel size": _with_planes("--voxel-size", "-0.01", name="--voxel-size"),
    "NaN roi box": _with_planes("--roi-box", "nan", "1", "-1", "1", "0", "1", name="--roi-box"),
    "inverted workspace": _with_planes("--workspace", "1", "-1", "-1", "1", "0", "1", name="--workspace"),
    "zero focal length": _with_planes("--fx", "0", "--fy", "500", "--cx", "1", "--cy", "1", name="--fx"),
    "negative depth scale": _with_planes("--depth-scale", "-1", name="--depth-scale"),
    "non-integer samples": _with_planes("--samples", "many", name="--samples"),
}


@pytest.mark.parametrize("case", list(ERROR_CASES))
def test_bad_input_exits_2_with_one_line(tmp_path, case):
    args, named = ERROR_CASES[case](tmp_path)
    before = sorted(os.listdir(tmp_path))
    proc = run_gpd(tmp_path, *args, "-o", "out.json")
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and proc.stderr.endswith("\n"), proc.stderr
    assert lines[0].startswith("gpd: error: "), lines[0]
    assert named in lines[0], lines[0]
    assert not (tmp_path / "out.json").exists()
    assert sorted(os.listdir(tmp_path)) == before  # no stray temporary or partial files


def test_console_script_reports_the_same(tmp_path):
    exe = Path(sys.executable).with_name("gpd")
    assert exe.is_file(), f"console script {exe} not installed"
    proc = run_gpd(tmp_path, "missing.npz", "-o", "out.json", exe=str(exe))
    assert proc.returncode == 2
    assert proc.stderr == "gpd: error: missing.npz: no such file\n"
    assert not (tmp_path / "out.json").exists()


def test_output_directory_missing_or_a_directory(tmp_path):
    _write_planes(tmp_path)
    (tmp_path / "adir").mkdir()
    for out, named in [("nodir/out.json", "nodir/out.json"), ("adir", "adir")]:
        proc = run_gpd(tmp_path, "planes.npz", "-o", out)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr
        assert len(proc.stderr.splitlines()) == 1 and f"-o {named}" in proc.stderr
    assert sorted(os.listdir(tmp_path)) == ["adir", "planes.npz"]
    assert os.listdir(tmp_path / "adir") == []


def test_empty_workspace_is_not_an_error(tmp_path):
    _write_planes(tmp_path)
    proc = run_gpd(tmp_path, "planes.npz", "--workspace", "10", "11", "10", "11", "10", "11", "-o", "out.json")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    out = json.loads((tmp_path / "out.json").read_text())
    assert out["grasps"] == []
    pattern = r"\b0 (of \d+ )?points left after the workspace crop"
    assert re.search(pattern, out["message"]), out["message"]
    assert re.search(pattern, proc.stdout), proc.stdout
    assert sorted(os.listdir(tmp_path)) == ["out.json", "planes.npz"]


def test_successful_run_writes_grasp_json(tmp_path):
    _write_planes(tmp_path)
    proc = run_gpd(tmp_path, "planes.npz", "--samples", "30", "-o", "out.json")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert sorted(os.listdir(tmp_path)) == ["out.json", "planes.npz"]
    out = json.loads((tmp_path / "out.json").read_text())
    assert set(out) == TOP_KEYS
    assert out["units"] == "metres" and out["frame"] == "cloud"
    assert out["clouds"] == ["planes.npz"] and out["seed"] == 0
    assert out["config"]["search"]["num_samples"] == 30
    assert isinstance(out["timing_s"], dict) and "load" in out["timing_s"]
    assert len(out["grasps"]) > 0, out["message"]
    assert out["message"] == ""
    for g in out["grasps"]:
        assert set(g) == GRASP_KEYS
        T = np.array(g["pose"], dtype=np.float64)
        assert T.shape == (4, 4)
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
        np.testing.assert_allclose(T[:3, 3], g["position"], atol=1e-12)
        np.testing.assert_allclose(R, np.column_stack([g["approach"], g["binormal"], g["axis"]]), atol=1e-12)
        assert 0 < g["width"] <= 0.2
        assert g["score"] is None or isinstance(g["score"], (int, float))
        assert g["antipodal"] in {"none", "half", "full", "unknown"}
        sample = np.asarray(g["sample"], dtype=np.float64)
        assert sample.shape == (3,)
        # samples are cloud points: on one of the two planes, inside the squares
        assert min(abs(sample[2] - 0.50), abs(sample[2] - 0.54)) < 1e-9
        assert np.all(np.abs(sample[:2]) <= 0.05 + 1e-9)
    assert len({tuple(g["sample"]) for g in out["grasps"]}) <= 30
