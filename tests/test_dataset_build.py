"""`gpd dataset build` / `verify`: shards, manifest, resuming after a kill, Ray = local."""
import functools
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from fixtures import SHARED_MESHES, run_gpd, write_mesh_list

MESHES = SHARED_MESHES
KIT = ["Amicelli", "BakingSoda", "BathDetergent"]
SMALL = ["--views-per-object", "2", "--samples-per-view", "25", "--max-per-class", "40", "--no-progress"]


_gpd = functools.partial(run_gpd, timeout=600)


@pytest.fixture(scope="module")
def mesh_list(tmp_path_factory):
    return write_mesh_list(tmp_path_factory.mktemp("meshes") / "meshes.txt", KIT, header="three small KIT meshes")


@pytest.fixture(scope="module")
def reference(mesh_list, tmp_path_factory):
    """An uninterrupted local build of the three meshes."""
    out = tmp_path_factory.mktemp("ref") / "ds"
    r = _gpd("dataset", "build", str(mesh_list), str(out), *SMALL, "--seed", "3", cwd=out.parent)
    assert r.returncode == 0, r.stderr
    return out


def _checksums(out):
    m = json.loads((out / "manifest.json").read_text())
    return {e["object"]: e["shard_sha256"] for e in m["objects"] if e["status"] == "done"}, m


def test_build_writes_shards_and_manifest(reference):
    from gpd.dataset.shards import read_shard
    from gpd.encoding.layout import CHANNEL_LAYOUTS

    sums, m = _checksums(reference)
    assert sorted(sums) == sorted(KIT)
    assert m["format"] == "gpd-dataset" and m["seed"] == 3 and m["channels"] == 15
    assert m["channel_names"] == list(CHANNEL_LAYOUTS[15])
    assert m["build"]["views_per_object"] == 2 and m["config"]["search"]["num_samples"] == 25
    assert m["split"]["val_views"] == [1]  # ceil(0.15 * 2) = 1 held-out view, the last
    total = 0
    for e in m["objects"]:
        assert len(e["mesh_sha256"]) == 64 and os.path.isabs(e["mesh_path"])
        shard = read_shard(str(reference / e["shard"]))
        assert shard.images.shape[1:] == (15, 60, 60) and shard.images.dtype == np.uint8
        assert len(shard.images) == len(shard.labels) == len(shard.view) == len(shard.T_cloud_hand)
        assert {"negative": int((shard.labels == 0).sum()), "positive": int((shard.labels == 1).sum())} == e["counts"]
        # balanced per view: at most 40 of each label in each view
        for v in np.unique(shard.view):
            assert np.bincount(shard.labels[shard.view == v], minlength=2).max() <= 40
        assert shard.views_T.shape == (2, 4, 4) and np.all(shard.views_points > 100)
        R = shard.T_cloud_hand[:, :3, :3]
        assert np.allclose(np.einsum("mji,mjk->mik", R, R), np.eye(3), atol=1e-9)
        total += len(shard.labels)
    assert m["counts"]["exemplars"] == total > 50
    assert m["counts"]["positive"] > 0 and m["counts"]["negative"] > 0
    r = _gpd("dataset", "verify", str(reference), cwd=reference.parent)
    assert r.returncode == 0 and "OK" in r.stdout


def test_killed_build_resumes_to_the_same_dataset(mesh_list, reference, tmp_path):
    out = tmp_path / "ds"
    proc = subprocess.Popen([sys.executable, "-m", "gpd.cli", "dataset", "build", str(mesh_list), str(out),
                             *SMALL, "--seed", "3"], cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and not list((out / "shards").glob("*.h5")) and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)  # in the middle of the second object
    proc.wait()
    done_before = len(list((out / "shards").glob("*.h5")))
    assert 1 <= done_before < len(KIT)
    r = _gpd("dataset", "build", str(mesh_list), str(out), *SMALL, "--seed", "3", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert _checksums(out)[0] == _checksums(reference)[0]
    assert not list((out / "shards").glob(".*.tmp"))
    # a rerun of a finished build does nothing new
    before = {p.name: p.stat().st_mtime_ns for p in (out / "shards").glob("*.h5")}
    r = _gpd("dataset", "build", str(mesh_list), str(out), *SMALL, "--seed", "3", cwd=tmp_path)
    assert r.returncode == 0
    assert before == {p.name: p.stat().st_mtime_ns for p in (out / "shards").glob("*.h5")}
    # other settings in the same directory are refused
    r = _gpd("dataset", "build", str(mesh_list), str(out), *SMALL, "--seed", "4", cwd=tmp_path)
    assert r.returncode == 2 and "other settings" in r.stderr


def test_verify_catches_a_truncated_shard(reference, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(reference, out)
    shard = sorted((out / "shards").glob("*.h5"))[0]
    data = shard.read_bytes()
    shard.write_bytes(data[: len(data) // 2])
    r = _gpd("dataset", "verify", str(out), cwd=tmp_path)
    assert r.returncode == 1 and shard.name in r.stdout and "problem" in r.stdout


def test_ray_backend_gives_the_local_result(mesh_list, reference, tmp_path):
    out = tmp_path / "ray"
    r = _gpd("dataset", "build", str(mesh_list), str(out), *SMALL, "--seed", "3", "--backend", "ray",
             "--workers", "2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert _checksums(out)[0] == _checksums(reference)[0]


def test_local_workers_give_the_same_result(mesh_list, reference, tmp_path):
    out = tmp_path / "w2"
    r = _gpd("dataset", "build", str(mesh_list), str(out), *SMALL, "--seed", "3", "--workers", "2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert _checksums(out)[0] == _checksums(reference)[0]


def test_unusable_meshes_are_skipped_with_a_warning(tmp_path):
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "empty.obj").write_text("# nothing\n")
    (tmp_path / "m" / "huge.obj").write_text("v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 0 10\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    r = _gpd("dataset", "build", str(tmp_path / "m"), str(tmp_path / "ds"), *SMALL, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert m["counts"]["skipped"] == 2 and m["counts"]["objects"] == 0
    assert all(e["status"] == "skipped" and e["reason"] for e in m["objects"])
    assert "empty.obj" in r.stderr and "huge.obj" in r.stderr and "Traceback" not in r.stderr


def test_bad_build_input_is_one_line(tmp_path):
    for args in (["build", str(tmp_path / "nowhere"), str(tmp_path / "ds")],
                 ["build", str(MESHES / "kit"), str(tmp_path / "ds"), "--views-per-object", "0"],
                 ["verify", str(tmp_path)]):
        r = _gpd("dataset", *args, cwd=tmp_path)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr
