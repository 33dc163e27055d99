"""Cloud readers: PCD (all DATA kinds, written here and PCL's/real sensors'), PLY, NPY/NPZ, depth
images with intrinsics, merging several clouds; the LZF codec; bad files."""
from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from gpd.errors import GpdInputError
from gpd.io.clouds import Intrinsics, load_cloud, load_clouds
from gpd.io.pcd import lzf_compress, lzf_decompress, read_pcd, write_pcd

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CLOUDS_DIR = SHARED_DATA / "clouds"
needs_shared_data = pytest.mark.skipif(
    not SHARED_DATA.is_dir(), reason=f"real sensor data not present: {SHARED_DATA} is missing")
REAL_PCDS = sorted(CLOUDS_DIR.rglob("*.pcd")) if CLOUDS_DIR.is_dir() else []
REAL_NPZS = sorted(CLOUDS_DIR.rglob("*.npz")) if CLOUDS_DIR.is_dir() else []

DATA_KINDS = ("ascii", "binary", "binary_compressed")
VIEWPOINT = (0.25, -0.5, 1.125, 1.0, 0.0, 0.0, 0.0)


def _fields(rng, n):
    """x/y/z float32 with NaN rows (two whole rows, one row with only z NaN), a uint32 label that
    uses the whole range and a COUNT 2 float64 field."""
    xyz = rng.normal(scale=0.3, size=(n, 3)).astype(np.float32)
    xyz[[3, n - 1]] = np.nan
    xyz[7, 2] = np.nan
    label = rng.integers(0, 2**32, size=n, dtype=np.uint32)
    label[:2] = (0, 2**32 - 1)
    return {"x": xyz[:, 0].copy(), "y": xyz[:, 1].copy(), "z": xyz[:, 2].copy(), "label": label,
            "pair": rng.normal(size=(n, 2))}


def _xyz(fields):
    return np.stack([fields["x"], fields["y"], fields["z"]], axis=1)


def _files(directory):
    return sorted(os.listdir(directory))


# --- PCD round trips ---------------------------------------------------------------------------

@pytest.mark.parametrize("kind", DATA_KINDS)
@pytest.mark.parametrize("width,height", [(8, 5), (40, 1)], ids=["organised", "unorganised"])
def test_pcd_round_trip(tmp_path, kind, width, height):
    rng = np.random.default_rng(width * 10 + DATA_KINDS.index(kind))
    fields = _fields(rng, width * height)
    path = tmp_path / f"cloud_{kind}.pcd"
    write_pcd(str(path), fields, width, height, data=kind, viewpoint=VIEWPOINT)
    assert _files(tmp_path) == [path.name]  # the temporary file was renamed, none left behind
    assert f"DATA {kind}\n".encode() in path.read_bytes()[:400]

    pcd = read_pcd(str(path))
    assert (pcd.width, pcd.height, pcd.num_points) == (width, height, width * height)
    np.testing.assert_array_equal(pcd.viewpoint, VIEWPOINT)
    assert list(pcd.fields) == list(fields)
    for name, arr in fields.items():
        assert pcd.fields[name].dtype == arr.dtype, name
        assert pcd.fields[name].shape == arr.shape, name
        np.testing.assert_array_equal(pcd.fields[name], arr)  # NaN == NaN here, bit-exact otherwise

    xyz = _xyz(fields)
    finite = np.all(np.isfinite(xyz), axis=1)
    assert finite.sum() == width * height - 3
    cloud = load_cloud(str(path))
    np.testing.assert_array_equal(cloud.points, xyz[finite].astype(np.float64))  # same order
    np.testing.assert_array_equal(cloud.camera_positions, [VIEWPOINT[:3]])
    assert cloud.seen_by.shape == (finite.sum(), 1) and cloud.seen_by.all()
    assert cloud.normals is None

    moved = load_cloud(str(path), camera=(1.0, -2.0, 3.5))  # what --camera does
    np.testing.assert_array_equal(moved.camera_positions, [[1.0, -2.0, 3.5]])
    np.testing.assert_array_equal(moved.points, cloud.points)

    # An independent reader (open3d's PCD reader, PCL-compatible LZF) sees the same points.
    o3d_pts = np.asarray(o3d.io.read_point_cloud(str(path), remove_nan_points=False).points)
    assert o3d_pts.shape == xyz.shape
    assert np.array_equal(np.isnan(o3d_pts), np.isnan(xyz))
    np.testing.assert_allclose(o3d_pts[finite], xyz[finite], rtol=0, atol=1e-7)


def test_pcd_normals_fields_become_cloud_normals(tmp_path):
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(6, 3)).astype(np.float32)
    nrm = rng.normal(size=(6, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm[2, 1] = np.nan  # a point with a NaN normal goes, like a NaN point
    fields = {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2],
              "normal_x": nrm[:, 0], "normal_y": nrm[:, 1], "normal_z": nrm[:, 2]}
    write_pcd(str(tmp_path / "n.pcd"), fields, 6, 1, data="binary")
    cloud = load_cloud(str(tmp_path / "n.pcd"))
    keep = [0, 1, 3, 4, 5]
    np.testing.assert_array_equal(cloud.points, pts[keep].astype(np.float64))
    np.testing.assert_array_equal(cloud.normals, nrm[keep])
    np.testing.assert_array_equal(cloud.camera_positions, [[0.0, 0.0, 0.0]])  # default VIEWPOINT


def test_pcd_binary_compressed_is_compressed(tmp_path):
    n = 2000
    fields = {"x": np.zeros(n, np.float32), "y": np.linspace(0, 1, n, dtype=np.float32),
              "z": np.ones(n, np.float32)}
    path = tmp_path / "c.pcd"
    write_pcd(str(path), fields, n, 1, data="binary_compressed")
    raw = path.read_bytes()
    body = raw[raw.index(b"DATA binary_compressed\n") + len(b"DATA binary_compressed\n"):]
    comp_size, raw_size = struct.unpack("<II", body[:8])
    assert raw_size == 3 * 4 * n and len(body) == 8 + comp_size
    assert comp_size < raw_size / 2  # the zero and one columns compress to almost nothing
    np.testing.assert_array_equal(read_pcd(str(path)).fields["y"], fields["y"])


def test_write_pcd_rejects_bad_fields_and_leaves_no_file(tmp_path):
    good = {"x": np.zeros(4, np.float32), "y": np.zeros(4, np.float32), "z": np.zeros(4, np.float32)}
    with pytest.raises(ValueError, match="must be"):
        write_pcd(str(tmp_path / "a.pcd"), {**good, "z": np.zeros(3, np.float32)}, 4, 1)
    with pytest.raises(ValueError, match="dtype"):
        write_pcd(str(tmp_path / "a.pcd"), {**good, "flag": np.zeros(4, bool)}, 4, 1)
    with pytest.raises(ValueError, match="data"):
        write_pcd(str(tmp_path / "a.pcd"), good, 4, 1, data="lz4")
    with pytest.raises(ValueError, match="viewpoint"):
        write_pcd(str(tmp_path / "a.pcd"), good, 4, 1, viewpoint=(0, 0, 0))
    with pytest.raises(ValueError):
        write_pcd(str(tmp_path / "a.pcd"), good, 2, 3)  # 6 points declared, 4 given
    assert _files(tmp_path) == []


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="named pipes are POSIX only")
def test_writing_onto_a_pipe_or_device_writes_through_it_and_leaves_it_in_place(tmp_path):
    """A path that is not a regular file (``/dev/null``, ``/dev/stdout``, a named pipe) is written
    to, never renamed over: a rename would put a regular file where the device was."""
    import stat
    import threading

    from gpd.io.grasps import write_json_atomic

    pipe = tmp_path / "out.fifo"
    fields = {"x": np.arange(3, dtype=np.float32), "y": np.zeros(3, np.float32), "z": np.ones(3, np.float32)}
    for write, check in ((lambda: write_json_atomic(str(pipe), {"a": 1}), lambda b: json.loads(b) == {"a": 1}),
                         (lambda: write_pcd(str(pipe), fields, 3), lambda b: b.startswith(b"# .PCD v0.7"))):
        os.mkfifo(pipe)
        got = []
        reader = threading.Thread(target=lambda: got.append(pipe.read_bytes()), daemon=True)
        reader.start()
        write()
        reader.join(timeout=10)
        assert not reader.is_alive() and check(got[0])
        assert stat.S_ISFIFO(os.stat(pipe).st_mode)
        assert _files(tmp_path) == ["out.fifo"]  # no temporary file beside it
        pipe.unlink()


@pytest.mark.skipif(not hasattr(os, "symlink"), reason="needs symbolic links")
def test_writing_through_a_symlink_replaces_its_target_and_keeps_the_link_and_permissions(tmp_path):
    """An output path that is a symbolic link stays one (a rename onto it would put a regular file
    in the link's place): the file it points to is replaced, keeping its permission bits. A
    dangling link gets its target created; one into a missing directory is a one-line error."""
    import stat

    from gpd.errors import GpdInputError
    from gpd.io.grasps import write_json_atomic

    store = tmp_path / "store"
    store.mkdir()
    real, link = store / "real.json", tmp_path / "latest.json"
    real.write_text("{}")
    os.chmod(real, 0o640)
    link.symlink_to(real)
    write_json_atomic(str(link), {"a": 1})
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert json.loads(real.read_text()) == {"a": 1}
    assert stat.S_IMODE(os.stat(real).st_mode) == 0o640
    assert sorted(p.name for p in store.iterdir()) == ["real.json"]  # no temporary file left

    dangling = tmp_path / "new.json"
    dangling.symlink_to(store / "made.json")
    write_json_atomic(str(dangling), {"b": 2})
    assert dangling.is_symlink() and json.loads((store / "made.json").read_text()) == {"b": 2}

    broken = tmp_path / "broken.json"
    broken.symlink_to(tmp_path / "missing" / "x.json")
    with pytest.raises(GpdInputError, match="broken.json: links to .*x.json, whose directory does not exist"):
        write_json_atomic(str(broken), {"c": 3})


# --- LZF ---------------------------------------------------------------------------------------

def _lzf_inputs():
    rng = np.random.default_rng(11)
    cases = {
        "empty": b"",
        "one byte": b"\x7f",
        "two bytes": b"ab",
        "three same": b"zzz",
        "four same": b"aaaa",
        "random 31": rng.bytes(31),
        "random 32": rng.bytes(32),
        "random 33": rng.bytes(33),
        "random 20000": rng.bytes(20000),
        "run 10000": b"a" * 10000,  # overlapping back references (offset 1), long lengths
        "period 3": b"abc" * 3000,
        "zeros 100000": bytes(100000),
        "floats": np.repeat(rng.normal(size=500).astype(np.float32), 7).tobytes(),
        # repeats of a random block beyond the 8 KiB window, inside it, and at its very edge
        "far repeat": (lambda blk: blk + rng.bytes(9000) + blk + rng.bytes(7600) + blk)(rng.bytes(500)),
        "window edge": b"".join((lambda blk: blk + rng.bytes(8192 - 16 + d) + blk)(rng.bytes(16))
                                for d in (-1, 0, 1, 2)),
        "mixed": b"".join(rng.bytes(int(k)) + b"x" * int(r) for k, r in rng.integers(0, 300, (60, 2))),
    }
    return list(cases.items())


@pytest.mark.parametrize("data", [d for _, d in _lzf_inputs()], ids=[k for k, _ in _lzf_inputs()])
def test_lzf_round_trip(data):
    comp = lzf_compress(data)
    assert lzf_decompress(comp, len(data)) == data
    # Incompressible input grows by at most one control byte per 32-byte literal run.
    assert len(comp) <= len(data) + (len(data) + 31) // 32


def test_lzf_compresses_repetitive_data():
    assert lzf_compress(b"") == b""
    assert lzf_compress(b"\x05") == b"\x00\x05"  # one literal run of one byte
    assert len(lzf_compress(b"a" * 10000)) < 200  # back references of up to 264 bytes
    assert len(lzf_compress(b"abc" * 3000)) < 200


def test_lzf_decompress_rejects_corrupt_data():
    with pytest.raises(ValueError, match="back reference"):
        lzf_decompress(b"\x20\x00", 3)  # a reference before the start of the output
    with pytest.raises(ValueError, match="literal run"):
        lzf_decompress(b"\x05ab", 6)  # a 6-byte literal run with 2 bytes left
    with pytest.raises(ValueError):
        lzf_decompress(lzf_compress(b"hello world"), 5)  # more output than room


# --- real sensor data ----------------------------------------------------------------------------

def _header_points(path: Path) -> int:
    with open(path, "rb") as f:
        for raw in f:
            words = raw.decode("ascii", errors="replace").split()
            if words and words[0].upper() == "POINTS":
                return int(words[1])
            if words and words[0].upper() == "DATA":
                break
    raise AssertionError(f"{path}: no POINTS line before DATA")


@needs_shared_data
def test_real_clouds_are_there():
    assert len(REAL_PCDS) > 0, f"no .pcd file under {CLOUDS_DIR}"
    assert len(REAL_NPZS) > 0, f"no .npz file under {CLOUDS_DIR}"


@needs_shared_data
@pytest.mark.parametrize("path", REAL_PCDS, ids=lambda p: str(p.relative_to(CLOUDS_DIR)))
def test_real_pcd_loads(path):
    pcd = read_pcd(str(path))
    assert pcd.num_points == _header_points(path)
    xyz = np.stack([pcd.fields[a] for a in "xyz"], axis=1).astype(np.float64)
    finite = np.all(np.isfinite(xyz), axis=1)
    assert finite.sum() > 0
    cloud = load_cloud(str(path))
    assert len(cloud) == finite.sum()
    np.testing.assert_array_equal(cloud.points, xyz[finite])
    np.testing.assert_array_equal(cloud.camera_positions, [pcd.viewpoint[:3]])
    # open3d's reader, independent of ours, finds the same finite points.
    o3d_pts = np.asarray(o3d.io.read_point_cloud(str(path), remove_nan_points=True).points)
    assert o3d_pts.shape == cloud.points.shape
    np.testing.assert_allclose(o3d_pts, cloud.points, rtol=0, atol=1e-6)


@needs_shared_data
@pytest.mark.parametrize("path", REAL_NPZS, ids=lambda p: str(p.relative_to(CLOUDS_DIR)))
def test_real_depth_npz_loads(path):
    with np.load(path) as data:
        assert {"depth", "intrinsics_matrix"} <= set(data.files)
        depth = np.asarray(data["depth"], dtype=np.float64)
        K = np.asarray(data["intrinsics_matrix"], dtype=np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    assert valid.sum() > 0
    cloud = load_cloud(str(path))
    assert len(cloud) == valid.sum()
    np.testing.assert_array_equal(cloud.camera_positions, [[0.0, 0.0, 0.0]])
    # The first and last valid pixels (row-major) back-project through K.
    vs, us = np.nonzero(valid)
    for i in (0, -1):
        z = depth[vs[i], us[i]]
        expected = [(us[i] - K[0, 2]) * z / K[0, 0], (vs[i] - K[1, 2]) * z / K[1, 1], z]
        np.testing.assert_allclose(cloud.points[i], expected, rtol=0, atol=1e-12)


# --- other formats -------------------------------------------------------------------------------

def test_ply_ascii_with_normals(tmp_path):
    pts = np.array([[0.1, 0.2, 0.3], [np.nan, 0.0, 0.0], [0.30000000000000004, 1e-5, 2.0], [-1.5, 2.25, 0.7]])
    nrm = np.array([[0, 0, 1], [0, 1, 0], [1, 0, 0], [0.6, 0.8, 0]], dtype=np.float64)
    lines = ["ply", "format ascii 1.0", f"element vertex {len(pts)}"]
    lines += [f"property double {p}" for p in ("x", "y", "z", "nx", "ny", "nz")]
    lines += ["end_header"] + [" ".join(repr(float(v)) for v in row) for row in np.hstack([pts, nrm])]
    path = tmp_path / "c.ply"
    path.write_text("\n".join(lines) + "\n")
    cloud = load_cloud(str(path))
    keep = [0, 2, 3]
    np.testing.assert_array_equal(cloud.points, pts[keep])
    np.testing.assert_array_equal(cloud.normals, nrm[keep])
    np.testing.assert_array_equal(cloud.camera_positions, [[0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(load_cloud(str(path), camera=[0, 0, -1]).camera_positions, [[0, 0, -1]])


def test_npy_points_and_points_with_normals(tmp_path):
    rng = np.random.default_rng(5)
    arr = rng.normal(size=(10, 6))
    arr[4, 1] = np.nan  # a NaN point
    arr[6, 5] = np.inf  # a non-finite normal
    np.save(tmp_path / "p3.npy", arr[:, :3])
    np.save(tmp_path / "p6.npy", arr)
    c3 = load_cloud(str(tmp_path / "p3.npy"))
    keep3 = [i for i in range(10) if i != 4]
    np.testing.assert_array_equal(c3.points, arr[keep3, :3])
    assert c3.normals is None
    c6 = load_cloud(str(tmp_path / "p6.npy"), camera=(0.0, 0.0, 2.0))
    keep6 = [i for i in range(10) if i not in (4, 6)]
    np.testing.assert_array_equal(c6.points, arr[keep6, :3])
    np.testing.assert_array_equal(c6.normals, arr[keep6, 3:])
    np.testing.assert_array_equal(c6.camera_positions, [[0.0, 0.0, 2.0]])
    # An (N,3) array stays points even when intrinsics are given (for depth images of other files).
    c3k = load_cloud(str(tmp_path / "p3.npy"), intrinsics=Intrinsics(500, 500, 1, 1))
    np.testing.assert_array_equal(c3k.points, c3.points)


def test_npz_points_normals_cameras_seen_by(tmp_path):
    rng = np.random.default_rng(6)
    pts = rng.normal(size=(7, 3))
    pts[2, 0] = np.nan
    nrm = rng.normal(size=(7, 3))
    cams = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, -1.0]])
    seen = np.array([[1, 0], [0, 1], [1, 1], [1, 0], [1, 1], [0, 1], [1, 0]], dtype=bool)
    np.savez(tmp_path / "c.npz", points=pts, normals=nrm, camera_positions=cams, seen_by=seen)
    cloud = load_cloud(str(tmp_path / "c.npz"))
    keep = [0, 1, 3, 4, 5, 6]
    np.testing.assert_array_equal(cloud.points, pts[keep])
    np.testing.assert_array_equal(cloud.normals, nrm[keep])
    np.testing.assert_array_equal(cloud.camera_positions, cams)
    np.testing.assert_array_equal(cloud.seen_by, seen[keep])
    # --camera replaces the file's cameras: one camera that saw every point.
    moved = load_cloud(str(tmp_path / "c.npz"), camera=(0, 0, 5))
    np.testing.assert_array_equal(moved.camera_positions, [[0, 0, 5]])
    assert moved.seen_by.shape == (6, 1) and moved.seen_by.all()


def _pinhole(depth_m, fx, fy, cx, cy):
    v, u = np.nonzero(np.isfinite(depth_m) & (depth_m > 0))
    z = depth_m[v, u]
    return np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=1), v, u


def test_depth_png_millimetres_with_intrinsics_json(tmp_path):
    rng = np.random.default_rng(7)
    mm = rng.integers(300, 4000, size=(6, 9)).astype(np.uint16)
    mm[0, 0] = mm[2, 5] = mm[5, 8] = 0  # no reading
    mm[1, 1] = 65535
    png = tmp_path / "depth.png"
    assert o3d.io.write_image(str(png), o3d.geometry.Image(mm))
    fx, fy, cx, cy = 525.0, 520.5, 4.25, 2.75
    (tmp_path / "K.json").write_text(json.dumps({"fx": fx, "fy": fy, "cx": cx, "cy": cy}))
    (tmp_path / "K3.json").write_text(json.dumps({"K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]}))
    expected, v, u = _pinhole(mm.astype(np.float64) / 1000.0, fx, fy, cx, cy)
    assert len(expected) == mm.size - 3
    for name in ("K.json", "K3.json"):
        cloud = load_cloud(str(png), intrinsics=Intrinsics.from_json(str(tmp_path / name)))
        assert len(cloud) == len(expected)
        np.testing.assert_allclose(cloud.points, expected, rtol=0, atol=1e-12)
        # a few pixels, by hand: (row, col) -> the row-major index among valid pixels
        for row, col in [(0, 1), (1, 1), (3, 4), (5, 7)]:
            i = int(np.flatnonzero((v == row) & (u == col))[0])
            z = mm[row, col] / 1000.0
            np.testing.assert_allclose(cloud.points[i], [(col - cx) * z / fx, (row - cy) * z / fy, z],
                                       rtol=0, atol=1e-12)
    # An explicit depth_scale (here 0.1 mm per unit) wins over the PNG default.
    (tmp_path / "Ks.json").write_text(json.dumps({"fx": fx, "fy": fy, "cx": cx, "cy": cy, "depth_scale": 1e-4}))
    scaled = load_cloud(str(png), intrinsics=Intrinsics.from_json(str(tmp_path / "Ks.json")))
    np.testing.assert_allclose(scaled.points, expected / 10.0, rtol=0, atol=1e-12)


def test_depth_npy_metres_with_intrinsics(tmp_path):
    depth = np.full((4, 5), 0.8)
    depth[0, 1] = np.nan
    depth[2, 2] = 0.0
    depth[3, 0] = -0.5
    depth[1, 3] = 1.25
    np.save(tmp_path / "d.npy", depth)
    intr = Intrinsics(fx=300.0, fy=310.0, cx=2.0, cy=1.5)
    cloud = load_cloud(str(tmp_path / "d.npy"), intrinsics=intr)
    expected, v, u = _pinhole(depth, 300.0, 310.0, 2.0, 1.5)
    assert len(cloud) == depth.size - 3
    np.testing.assert_allclose(cloud.points, expected, rtol=0, atol=1e-12)
    i = int(np.flatnonzero((v == 1) & (u == 3))[0])
    np.testing.assert_allclose(cloud.points[i], [(3 - 2.0) * 1.25 / 300.0, (1 - 1.5) * 1.25 / 310.0, 1.25],
                               rtol=0, atol=1e-12)
    with pytest.raises(GpdInputError, match="d.npy: .*needs intrinsics"):
        load_cloud(str(tmp_path / "d.npy"))


def test_intrinsics_are_validated():
    for bad in [(0, 1, 0, 0), (1, -1, 0, 0), (1, 1, np.nan, 0), (np.inf, 1, 0, 0)]:
        with pytest.raises(GpdInputError, match="intrinsics"):
            Intrinsics(*bad)
    with pytest.raises(GpdInputError, match="depth_scale"):
        Intrinsics(1, 1, 0, 0, depth_scale=0)


def test_load_clouds_merges_with_block_diagonal_seen_by(tmp_path):
    rng = np.random.default_rng(8)
    a = rng.normal(size=(5, 3))
    b = rng.normal(size=(3, 3))
    b[1] = np.nan
    np.save(tmp_path / "a.npy", a)
    write_pcd(str(tmp_path / "b.pcd"), {"x": b[:, 0], "y": b[:, 1], "z": b[:, 2]}, 3, 1,
              viewpoint=(9, 9, 9, 1, 0, 0, 0))
    c1, c2 = (0.0, 0.0, -1.0), (0.5, 0.0, -1.0)
    merged = load_clouds([str(tmp_path / "a.npy"), str(tmp_path / "b.pcd")], cameras=[c1, c2])
    np.testing.assert_array_equal(merged.points, np.vstack([a, b[[0, 2]]]))
    np.testing.assert_array_equal(merged.camera_positions, [c1, c2])
    expected_seen = np.zeros((7, 2), dtype=bool)
    expected_seen[:5, 0] = True
    expected_seen[5:, 1] = True
    np.testing.assert_array_equal(merged.seen_by, expected_seen)
    # Without --camera each file keeps its own camera (origin for NPY, VIEWPOINT for PCD).
    own = load_clouds([str(tmp_path / "a.npy"), str(tmp_path / "b.pcd")])
    np.testing.assert_array_equal(own.camera_positions, [[0, 0, 0], [9, 9, 9]])
    with pytest.raises(GpdInputError, match="--camera"):
        load_clouds([str(tmp_path / "a.npy"), str(tmp_path / "b.pcd")], cameras=[c1])


# --- bad files -----------------------------------------------------------------------------------

def _pcd_header(n, data="ascii", vp="0 0 0 1 0 0 0", points=None, width=None, count="1 1 1"):
    return (f"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT {count}\nWIDTH {n if width is None else width}\n"
            f"HEIGHT 1\nVIEWPOINT {vp}\nPOINTS {n if points is None else points}\nDATA {data}\n").encode()


BAD_FILES = {
    "vp.pcd": (_pcd_header(1, vp="a b c d e f g") + b"1 2 3\n", "VIEWPOINT"),
    "points.pcd": (_pcd_header(1, points="many") + b"1 2 3\n", "header"),
    "negwidth.pcd": (_pcd_header(1, width=-2, points=-2) + b"1 2 3\n", "WIDTH"),
    "count0.pcd": (_pcd_header(1, count="1 1 0") + b"1 2 3\n", "COUNT"),
    "text.pcd": (_pcd_header(1) + b"1 two 3\n", "ascii"),
    "short.pcd": (_pcd_header(2) + b"1 2 3\n", "truncated"),
    "kind.pcd": (_pcd_header(1, data="zip") + b"1 2 3\n", "DATA"),
    "lzf.pcd": (_pcd_header(2, data="binary_compressed") + struct.pack("<II", 4, 24) + b"\x20\x00\x00\x00", "LZF"),
    "huge.pcd": (_pcd_header(1000, data="binary_compressed") + struct.pack("<II", 4, 12000) + b"\x00\x00\x00\x00", "LZF"),
    "header.pcd": (b"\x00\x01garbage\nmore garbage\n", "malformed"),
    "zip.npz": (b"PK\x03\x04" + b"not a zip" * 20, "npz"),
    "magic.npy": (b"\x93NUMPY" + b"garbage" * 20, "npy"),
    "magic.ply": (b"solid nonsense\n", "PLY"),
    "body.ply": (b"ply\nformat ascii 1.0\nelement vertex 3\nnonsense\n", "PLY"),
    "magic.png": (b"GIF89a" + bytes(40), "PNG"),
    "body.png": (b"\x89PNG\r\n\x1a\n" + bytes(40), "PNG"),
    "cloud.xyz": (b"1 2 3\n", "extension"),
}


@pytest.mark.parametrize("name", list(BAD_FILES))
def test_bad_file_raises_naming_it(tmp_path, name):
    content, what = BAD_FILES[name]
    path = tmp_path / name
    path.write_bytes(content)
    intr = Intrinsics(500, 500, 2, 2) if name.endswith(".png") else None
    with pytest.raises(GpdInputError) as info:
        load_cloud(str(path), intrinsics=intr)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg
    assert what.lower() in msg.lower()


@pytest.mark.parametrize("arrays,what", [
    ({"points": np.array([[1, "a", 3]], dtype=object)}, "allow_pickle"),
    ({"points": np.array([["a", "b", "c"]])}, "float"),
    ({"points": np.zeros((4, 2))}, "'points'"),
    ({"points": np.zeros((4, 3)), "camera_positions": np.zeros((2, 2))}, "'camera_positions'"),
    ({"points": np.zeros((4, 3)), "camera_positions": [[0, 0, np.nan]]}, "not finite"),
    ({"points": np.zeros((4, 3)), "seen_by": np.ones((3, 1), bool)}, "'seen_by'"),
    ({"points": np.zeros((4, 3)), "normals": np.zeros((3, 3))}, "'normals'"),
    ({"depth": np.ones((2, 2)), "intrinsics_matrix": np.eye(2)}, "3x3"),
    ({"depth": np.ones((2, 2))}, "intrinsics"),
    ({"depth": np.ones((2, 2, 2)), "intrinsics_matrix": np.eye(3)}, "(H,W)"),
    ({"colors": np.ones((2, 3))}, "'points' or a 'depth'"),
], ids=["object", "strings", "points shape", "cameras shape", "nan camera", "seen_by shape",
        "normals shape", "bad K", "no K", "depth shape", "no points"])
def test_bad_npz_raises_naming_it(tmp_path, arrays, what):
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(GpdInputError) as info:
        load_cloud(str(path))
    assert str(info.value).startswith(f"{path}: ") and what in str(info.value)


def test_missing_empty_directory_and_nan_camera(tmp_path):
    with pytest.raises(GpdInputError, match="no such file"):
        load_cloud(str(tmp_path / "nope.pcd"))
    (tmp_path / "empty.npz").write_bytes(b"")
    with pytest.raises(GpdInputError, match="empty file"):
        load_cloud(str(tmp_path / "empty.npz"))
    (tmp_path / "dir.pcd").mkdir()
    with pytest.raises(GpdInputError, match="directory"):
        load_cloud(str(tmp_path / "dir.pcd"))
    np.save(tmp_path / "p.npy", np.zeros((3, 3)))
    with pytest.raises(GpdInputError, match="--camera"):
        load_cloud(str(tmp_path / "p.npy"), camera=(np.nan, 0, 0))
    write_pcd(str(tmp_path / "vp.pcd"), {a: np.zeros(2, np.float32) for a in "xyz"}, 2, 1,
              viewpoint=(np.nan, 0, 0, 1, 0, 0, 0))
    with pytest.raises(GpdInputError, match="vp.pcd: camera position"):
        load_cloud(str(tmp_path / "vp.pcd"))
