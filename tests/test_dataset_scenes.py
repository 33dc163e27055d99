"""`gpd dataset build --scene table|pile`: objects on a table (alone or in a pybullet pile) in the
training views, labelled against every mesh of the scene and the table."""
import functools
import json

import numpy as np
import pytest

from gpd.errors import GpdInputError
from fixtures import SHARED_MESHES, run_gpd, write_mesh_list

MESHES = SHARED_MESHES
KIT = ["Amicelli", "BakingSoda"]
SMALL = ["--views-per-object", "2", "--samples-per-view", "40", "--max-per-class", "30", "--no-progress"]

pytest.importorskip("pybullet")


_gpd = functools.partial(run_gpd, timeout=600)


@pytest.fixture(scope="module")
def mesh_list(tmp_path_factory):
    return write_mesh_list(tmp_path_factory.mktemp("meshes") / "meshes.txt", KIT)


@pytest.fixture(scope="module")
def table_ds(mesh_list, tmp_path_factory):
    out = tmp_path_factory.mktemp("table") / "ds"
    r = _gpd("dataset", "build", str(mesh_list), str(out), *SMALL, "--scene", "table", "--seed", "5", cwd=out.parent)
    assert r.returncode == 0, r.stderr
    return out


def _manifest(out):
    return json.loads((out / "manifest.json").read_text())


def _scene_meshes(shard, view):
    """The meshes of one view's scene in the world frame (the object first) and the labelling
    table, rebuilt from the shard's scene_views attribute."""
    from gpd.bench.scenes import label_table, transformed_mesh
    from gpd.dataset.meshes import load_mesh

    sv = json.loads(shard.attrs["scene_views"])[view]
    paths = {p.stem: str(p) for p in (MESHES / "kit").glob("*.obj")}
    world = [transformed_mesh(load_mesh(paths[name]).mesh, np.asarray(T)) for name, T in
             zip(sv["objects"], sv["T_world_object"])]
    return world, label_table(world), np.asarray(sv["T_world_object"][0])


def test_table_build_records_the_mode_and_is_reproducible(mesh_list, table_ds, tmp_path):
    m = _manifest(table_ds)
    assert m["scene"] == {"mode": "table", "objects_per_scene": 1}
    assert m["build"]["scene"] == "table" and m["build"]["objects_per_scene"] == 1
    assert m["counts"]["objects"] == 2 and m["counts"]["positive"] > 0 and m["counts"]["negative"] > 0
    # same seed, another directory (and a Python-level build): the same shards, byte for byte
    from gpd.dataset.build import BuildConfig, build_dataset

    again = build_dataset([l for l in mesh_list.read_text().split("\n") if l], str(tmp_path / "again"),
                          BuildConfig(views_per_object=2, samples_per_view=40, max_per_class=30, scene="table"),
                          seed=5, progress=False)
    sums = lambda man: {e["object"]: e["shard_sha256"] for e in man["objects"]}
    assert sums(again) == sums(m)
    # another seed gives another dataset
    other = build_dataset([str(MESHES / "kit" / "Amicelli.obj")], str(tmp_path / "other"),
                          BuildConfig(views_per_object=2, samples_per_view=40, max_per_class=30, scene="table"),
                          seed=6, progress=False)
    assert sums(other)["Amicelli"] != sums(m)["Amicelli"]
    r = _gpd("dataset", "verify", str(table_ds), cwd=table_ds.parent)
    assert r.returncode == 0 and "OK" in r.stdout


def test_table_views_show_the_table_and_hold_negatives_that_hit_it(table_ds):
    from gpd.dataset.labels import hand_hits_meshes
    from gpd.dataset.shards import read_shard
    from gpd.types import Grasps

    table_negatives = 0
    for e in _manifest(table_ds)["objects"]:
        shard = read_shard(str(table_ds / e["shard"]))
        assert shard.attrs["scene"] == "table"
        assert len(json.loads(shard.attrs["scene_views"])) == len(shard.views_T) == 2
        for v in np.unique(shard.view):
            world, table, T_world_object = _scene_meshes(shard, int(v))
            assert len(world) == 1
            # resting on the table: its lowest point at z = 0 (within pybullet's margin)
            assert abs(np.asarray(world[0].vertices)[:, 2].min()) < 5e-3
            rows = shard.view == v
            T = T_world_object[None] @ shard.T_cloud_hand[rows]  # stored in the object's frame
            n = len(T)
            hits = hand_hits_meshes(Grasps(T, shard.width[rows], np.full(n, np.nan), T[:, :3, 3], np.full(n, -1)),
                                    [table])
            labels = shard.labels[rows]
            assert not np.any(hits & (labels == 1)), "a positive whose hand touches the table"
            table_negatives += int(np.sum(hits & (labels == 0)))
            # the camera looks down at the object from 30-60 degrees off vertical
            Tc = T_world_object @ shard.views_T[int(v)]
            tilt = np.degrees(np.arccos(np.clip(-Tc[2, 2], -1, 1)))
            assert 29.9 <= tilt <= 60.1
    assert table_negatives > 0


def test_pile_views_drop_neighbours_from_the_list(mesh_list, tmp_path):
    from gpd.dataset.build import BuildConfig, build_dataset
    from gpd.dataset.shards import read_shard

    paths = [l for l in mesh_list.read_text().split("\n") if l] + [str(MESHES / "kit" / "BathDetergent.obj")]
    out = tmp_path / "pile"
    m = build_dataset(paths[:1] + paths[1:], str(out), BuildConfig(views_per_object=2, samples_per_view=30,
                      max_per_class=20, scene="pile", objects_per_scene=3), seed=1, progress=False)
    assert m["scene"] == {"mode": "pile", "objects_per_scene": 3}
    for e in m["objects"]:
        shard = read_shard(str(out / e["shard"]))
        for sv in json.loads(shard.attrs["scene_views"]):
            assert sv["objects"][0] == e["object"]
            assert len(set(sv["objects"])) == len(sv["objects"]) <= 3
            assert set(sv["objects"]) <= {"Amicelli", "BakingSoda", "BathDetergent"}
        assert any(len(sv["objects"]) > 1 for sv in json.loads(shard.attrs["scene_views"]))


def test_pick_neighbours_excludes_the_object_and_follows_the_rng():
    from gpd.dataset.scenes import pick_neighbours

    pool = [f"/m/{c}.obj" for c in "abcdef"]
    a = pick_neighbours("/m/c.obj", pool, 3, np.random.default_rng(0))
    assert a == pick_neighbours("/m/c.obj", pool, 3, np.random.default_rng(0))
    assert len(set(a)) == 3 and "/m/c.obj" not in a
    assert sorted(pick_neighbours("/m/a.obj", pool[:3], 5, np.random.default_rng(1))) == ["/m/b.obj", "/m/c.obj"]


def test_bad_scene_options_are_one_line_errors(mesh_list, tmp_path):
    from gpd.dataset.build import BuildConfig

    for kwargs, match in (({"scene": "heap"}, "--scene"), ({"scene": "table", "objects_per_scene": 3}, "only with"),
                          ({"scene": "pile", "objects_per_scene": 1}, "at least 2"),
                          ({"scene": "pile", "objects_per_scene": 3, "scene_margin": -0.1}, "--scene-margin"),
                          ({"scene": "table", "tilt_deg": (50, 20)}, "tilt_deg")):
        with pytest.raises(GpdInputError, match=match):
            BuildConfig(**kwargs)
    for extra, match in ((["--scene", "table", "--objects-per-scene", "2"], "--objects-per-scene"),
                         (["--scene-margin", "0.1"], "--scene-margin")):
        r = _gpd("dataset", "build", str(mesh_list), str(tmp_path / "x"), *SMALL, *extra, cwd=tmp_path)
        assert r.returncode == 2 and match in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert not (tmp_path / "x" / "manifest.json").exists()


def test_isolated_manifest_from_before_the_scene_modes_still_resumes(tmp_path):
    """An isolated build whose manifest lacks the scene fields (made before they existed) is
    finished, not refused as built with other settings."""
    from gpd.dataset.build import BuildConfig, build_dataset

    out = tmp_path / "old"
    one = [str(MESHES / "kit" / "Amicelli.obj")]
    build = BuildConfig(views_per_object=1, samples_per_view=20, max_per_class=20)
    m = build_dataset(one, str(out), build, seed=2, progress=False)
    assert m["scene"]["mode"] == "isolated" and m["build"]["scene"] == "isolated"
    for k in ("scene", "objects_per_scene", "scene_margin", "tilt_deg"):
        del m["build"][k]
    (out / "manifest.json").write_text(json.dumps(m))
    again = build_dataset(one, str(out), build, seed=2, progress=False)
    assert again["objects"][0]["shard_sha256"] == m["objects"][0]["shard_sha256"]
    with pytest.raises(GpdInputError, match="other settings"):
        build_dataset(one, str(out), BuildConfig(views_per_object=1, samples_per_view=20, max_per_class=20,
                                                 scene="table"), seed=2, progress=False)
