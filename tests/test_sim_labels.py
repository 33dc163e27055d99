"""Labels by execution in the simulator (gpd.sim.labels, ``gpd dataset sim``): the images kept with
the planner's hands are the ones they were scored on, the hands executed are those selection
could choose, and a tiny labelled dataset reads back, resumes and fine-tunes."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("pybullet", reason="the sim extra is part of the test install (pip install -e '.[test]')")
trimesh = pytest.importorskip("trimesh")

from gpd.errors import GpdInputError  # noqa: E402
from gpd.sim.labels import SimLabelConfig, pick_hands, selectable  # noqa: E402
from gpd.sim.planners import Observation  # noqa: E402
from gpd.sim.world import SimWorld  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GPD = os.path.join(os.path.dirname(sys.executable), "gpd")
KIT = os.path.join(ROOT, "..", "shared", "data", "meshes", "kit")


def test_sim_label_config_alternates_scenes_and_holds_out_both_kinds():
    c = SimLabelConfig()
    assert [c.scene_kind(i) for i in range(4)] == ["pile", "packed", "pile", "packed"]
    assert SimLabelConfig(scene="packed").scene_kind(0) == "packed"
    assert [i for i in range(60) if c.is_val(i)] == [18, 19, 38, 39, 58, 59]  # a pile and a packed scene
    assert [i for i in range(30) if SimLabelConfig(scene="pile").is_val(i)] == [9, 19, 29]
    assert not any(SimLabelConfig(val_every=0).is_val(i) for i in range(30))
    for bad in ({"scene": "tray"}, {"objects": 0}, {"states": 0}, {"random": -1}, {"random": 0, "top": 0},
                {"min_overlap": -0.001}, {"object_scale": (0.9, 0.8)}, {"val_every": 1.5}, {"planner": -1},
                {"advance": "random"}, {"hard_only": 1, "advance": "planner"}, {"hard_only": True},
                {"random": 0, "top": 0, "planner": 0}, {"shapes": "coarse"}, {"label": "width"},
                {"label": "fit", "advance": "planner"}, {"label": "fit", "advance": "planner", "hard_only": True}):
        with pytest.raises(GpdInputError):
            SimLabelConfig(**bad)
    assert SimLabelConfig(random=0, top=0, planner=2, advance="planner", hard_only=True).hard_only
    assert SimLabelConfig(random=0, top=0, planner=2, label="fit").planner == 2  # the planner's own hands, not executed


def _twin(planner, **options):
    """A planner with ``planner``'s scorer and config and other options."""
    from gpd.sim.planners import GpdPlanner

    return GpdPlanner(planner.scorer, planner.config, np.random.default_rng(0), **options)


def test_planner_select_says_whether_the_first_pass_chose_and_matches_a_call(packed_view):
    """``select`` on one search's hands returns what ``__call__`` sends, and its flag is True
    exactly when ``__call__`` would not search again."""
    _, obs, f = packed_view
    top = float(f.grasps.score.max())
    for prefer, first in ((0.5, True), (min(top + 1e-3, 0.999), False)):
        planner = _twin(packed_view[0], prefer_score=prefer, max_searches=3)
        planner.feasible = lambda o, prune=False, keep_images=False: f  # every search finds these hands
        grasps, flag = planner.select(f, obs)
        assert flag is first and len(grasps) > 0
        rows = f.rows(grasps)
        np.testing.assert_array_equal(f.grasps.T_cloud_hand[rows], grasps.T_cloud_hand)
        if flag:
            assert np.all(grasps.score >= prefer) and np.all(f.unseen[rows] <= planner.max_unseen)
        sent = planner(obs)
        assert planner.last["searches"] == (1 if flag else 3)
        if flag:
            np.testing.assert_array_equal(sent.T_cloud_hand, grasps.T_cloud_hand)
    # a failure remembered within a metre of every hand: the first pass has none away from it
    planner = _twin(packed_view[0], prefer_score=0.5, avoid_radius=1.0)
    grasps, _ = planner.select(f, obs)
    planner.outcome(grasps.T_cloud_hand[0], False)
    again, flag = planner.select(f, obs)
    assert not flag and len(again) > 0


@pytest.fixture(scope="module")
def packed_view():
    """A packed scene of three boxes, its side view, and the default planner's feasible hands
    with their images (60 samples)."""
    from gpd.sim.cameras import capture_world
    from gpd.sim.clutter import camera_poses
    from gpd.sim.planners import planner_from_name
    from gpd.sim.scenes import packed_scene

    sizes = [(0.04, 0.05, 0.08), (0.05, 0.05, 0.05), (0.03, 0.06, 0.07)]
    with SimWorld() as world:
        packed_scene(world, [trimesh.creation.box(extents=s) for s in sizes], ["a", "b", "c"], np.random.default_rng(5))
        cams = camera_poses("side", [0.0, 0.0, 0.05])
        obs = Observation(capture_world(world, cams, np.random.default_rng(6)), (-0.15, 0.15, -0.15, 0.15, 0.0, 0.3), cams)
    planner = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1)
    return planner, obs, planner.feasible(obs, keep_images=True)


def test_feasible_keeps_the_image_each_hand_was_scored_on(packed_view):
    """The hands are pushed and centred after scoring, so their poses no longer give their
    images; the kept image must still give back each hand's score."""
    planner, obs, f = packed_view
    m = len(f.grasps)
    assert m > 10 and f.images.shape == (m, 15, 60, 60) and f.images.dtype == np.uint8
    np.testing.assert_allclose(planner.scorer.score_images(f.images), f.grasps.score, atol=1e-6)
    both = f.merged(f)
    assert both.images.shape[0] == 2 * m
    assert planner.feasible(obs).images is None


def test_feasible_keep_images_needs_an_image_scorer(packed_view):
    from gpd.sim.planners import planner_from_name

    _, obs, _ = packed_view
    with pytest.raises(ValueError, match="keep_images"):
        planner_from_name("antipodal", np.random.default_rng(0), samples=20).feasible(obs, keep_images=True)


def test_picked_hands_are_selectable_and_distinct(packed_view):
    from gpd.selection import approach_ok, width_ok

    planner, _, f = packed_view
    ok = selectable(f, 0.005)
    assert ok.sum() > 5
    deep = selectable(f, 0.03)
    assert 0 < deep.sum() < ok.sum()
    np.testing.assert_array_equal(deep, ok & (f.overlap >= 0.03))
    sel = f.config.selection
    assert np.all(f.overlap[ok] >= 0.005)
    assert np.all(width_ok(f.grasps[ok], f.config.hand, sel.min_width, sel.max_width))
    assert np.all(approach_ok(f.grasps[ok], sel.approach_direction, sel.approach_max_angle, None))
    idx, why = pick_hands(f, ok, 3, 2, 0.5, np.random.default_rng(0))
    assert len(idx) == len(why) == min(5, int(ok.sum())) and len(set(idx.tolist())) == len(idx)
    assert np.all(ok[idx]) and why[:3] == ["random"] * 3
    assert all(f.grasps.score[i] >= 0.5 for i, w in zip(idx, why) if w == "top")
    again, _ = pick_hands(f, ok, 3, 2, 0.5, np.random.default_rng(0))
    np.testing.assert_array_equal(idx, again)
    none, _ = pick_hands(f, np.zeros_like(ok), 3, 2, 0.5, np.random.default_rng(0))
    assert len(none) == 0
    planned = np.array([idx[0], idx[1], 7, 7 if idx[0] != 7 else 8, 9])
    more, why = pick_hands(f, ok, 3, 2, 0.5, np.random.default_rng(0), planned, 2)
    np.testing.assert_array_equal(more[:len(idx)], idx)  # the planner's hands come after, none twice
    extra = [i for i in dict.fromkeys(planned.tolist()) if i not in idx.tolist()][:2]
    assert more[len(idx):].tolist() == extra and why[len(idx):] == ["planner"] * len(extra)


def test_cli_dataset_sim_labels_resumes_and_fine_tunes(tmp_path):
    """One scene of two KIT objects, two states: the shards hold one exemplar per executed hand,
    the kept image reproduces the recorded score, a rerun relabels nothing, and ``gpd train
    --init`` fine-tunes on it."""
    from gpd.dataset.shards import read_shard
    from gpd.scoring.scorers import LeNetScorer
    from gpd.shipped import shipped_model_path, sim_model_path
    from gpd.training_data import DatasetIndex

    if not os.path.isdir(KIT):
        pytest.skip("../shared/data is not beside the checkout")
    listing = tmp_path / "objects.txt"
    listing.write_text("\n".join(os.path.join(KIT, n) for n in ("Amicelli.obj", "BakingSoda.obj")) + "\n")
    out = tmp_path / "sim"
    cmd = [GPD, "dataset", "sim", str(listing), str(out), "--scenes", "1", "--objects-per-scene", "2", "--states", "2",
           "--random", "2", "--top", "1", "--scene", "packed"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    shard = read_shard(str(out / manifest["objects"][0]["shard"]))
    trials = json.loads(shard.attrs["trials"])
    n = len(shard.labels)
    assert 1 <= n <= 6 and len(trials) == n and set(np.unique(shard.labels)) <= {0, 1}
    assert [t["success"] for t in trials] == [bool(v) for v in shard.labels]
    assert set(shard.view.tolist()) <= {0, 1} and shard.views_T.shape[0] == len(shard.views_points)
    assert manifest["counts"]["exemplars"] == n == len(DatasetIndex(str(out), "all", "object"))
    assert manifest["split"]["val_objects"] == []  # scene 0 is a training scene
    assert manifest["objects"][0]["views"] == len(shard.views_points) >= 1
    v = subprocess.run([GPD, "dataset", "verify", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert v.returncode == 0 and "OK" in v.stdout, v.stdout + v.stderr
    scores = LeNetScorer.from_path(sim_model_path(), threads=1).score_images(shard.images)  # the default scorer
    np.testing.assert_allclose(scores, [t["score"] for t in trials], atol=1e-4)
    before = (out / manifest["objects"][0]["shard"]).read_bytes()

    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "1 scene(s) already labelled" in r.stdout
    assert (out / manifest["objects"][0]["shard"]).read_bytes() == before

    model = tmp_path / "tuned.pt"
    r = subprocess.run([GPD, "train", str(out), "-o", str(model), "--init", shipped_model_path(), "--split", "object",
                        "--epochs", "1", "--lr", "1e-4", "--threads", "1", "--progress", "never"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert model.is_file()


def test_cli_dataset_sim_hard_states_and_merge(tmp_path):
    """``--advance planner --hard-only``: only states where the planner's first pass chose
    nothing are labelled, with the planner's own hands among those executed; the result merges
    with a default-settings dataset into one that ``gpd train`` reads, held-out scenes renamed."""
    from gpd.dataset.shards import read_shard
    from gpd.training_data import DatasetIndex

    if not os.path.isdir(KIT):
        pytest.skip("../shared/data is not beside the checkout")
    listing = tmp_path / "objects.txt"
    listing.write_text("\n".join(os.path.join(KIT, n) for n in ("Amicelli.obj", "BakingSoda.obj", "CoffeeBox.obj"))
                       + "\n")
    base = [GPD, "dataset", "sim", str(listing), "--objects-per-scene", "3", "--random", "1", "--top", "0",
            "--scene", "pile", "--seed", "3"]
    hard = tmp_path / "hard"
    r = subprocess.run(base[:4] + [str(hard)] + base[4:] + ["--scenes", "1", "--states", "3", "--planner-hands", "2",
                                                           "--advance", "planner", "--hard-only"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    manifest = json.loads((hard / "manifest.json").read_text())
    assert manifest["sim_labels"]["hard_only"] and manifest["sim_labels"]["advance"] == "planner"
    assert manifest["counts"]["exemplars"] > 0
    for e in manifest["objects"]:
        shard = read_shard(str(hard / e["shard"]))
        trials = json.loads(shard.attrs["trials"])
        assert all(t["hard"] for t in trials) and {t["picked_by"] for t in trials} <= {"random", "planner"}
        assert [t["state"] for t in trials] == shard.view.tolist()
        assert sorted(set(shard.view.tolist())) == list(range(len(shard.views_points)))  # labelled states only
        assert all(0 <= t["step"] < 3 for t in trials)
    easy = tmp_path / "easy"
    r = subprocess.run(base[:4] + [str(easy)] + base[4:] + ["--scenes", "1", "--states", "1", "--shapes", "fine"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert manifest["sim_labels"]["shapes"] == "pybullet"  # the default
    assert json.loads((easy / "manifest.json").read_text())["sim_labels"]["shapes"] == "fine"

    both = tmp_path / "both"
    r = subprocess.run([GPD, "dataset", "merge", str(both), str(hard), str(easy)], capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    merged = json.loads((both / "manifest.json").read_text())
    assert [e["object"] for e in merged["objects"]] == (
        [f"hard.{e['object']}" for e in manifest["objects"]] + ["easy.scene_00000"])
    m_easy = json.loads((easy / "manifest.json").read_text())
    assert merged["counts"]["exemplars"] == manifest["counts"]["exemplars"] + m_easy["counts"]["exemplars"]
    v = subprocess.run([GPD, "dataset", "verify", str(both)], capture_output=True, text=True, cwd=ROOT)
    assert v.returncode == 0 and "OK" in v.stdout, v.stdout + v.stderr
    assert len(DatasetIndex(str(both), "all", "object")) == merged["counts"]["exemplars"]
    # a held-out scene stays held out under its new name
    fake = json.loads((easy / "manifest.json").read_text())
    fake["split"]["val_objects"] = ["scene_00000"]
    (easy / "manifest.json").write_text(json.dumps(fake))
    r = subprocess.run([GPD, "dataset", "merge", str(tmp_path / "both2"), str(hard), str(easy)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert len(DatasetIndex(str(tmp_path / "both2"), "val", "object")) == m_easy["counts"]["exemplars"]
    # errors: one line, nothing written
    other = tmp_path / "other"
    shutil.copytree(easy, other)
    fake["config"]["image"]["size"] = 30  # other images: not the same exemplars
    (other / "manifest.json").write_text(json.dumps(fake))
    for args, words in (([str(both), str(hard), str(easy)], "already exists"),
                        ([str(tmp_path / "x"), str(hard), str(other)], "image differ"),
                        ([str(tmp_path / "x"), str(hard)], "at least two"),
                        ([str(tmp_path / "x"), str(hard), str(hard)], "same base name"),
                        ([str(tmp_path / "x"), str(hard), str(listing)], "not a gpd dataset")):
        r = subprocess.run([GPD, "dataset", "merge"] + args, capture_output=True, text=True, cwd=ROOT)
        assert r.returncode != 0 and words in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "x").exists() and not [p for p in os.listdir(tmp_path) if p.startswith(".tmp")]


def test_cli_dataset_sim_errors(tmp_path):
    missing = tmp_path / "nothing.txt"
    r = subprocess.run([GPD, "dataset", "sim", str(missing), str(tmp_path / "out")], capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode != 0 and str(missing) in r.stderr and len(r.stderr.strip().splitlines()) == 1
    listing = tmp_path / "two.txt"
    box = tmp_path / "box.obj"
    trimesh.creation.box(extents=(0.04, 0.05, 0.06)).export(box)
    listing.write_text(f"{box}\n")
    r = subprocess.run([GPD, "dataset", "sim", str(listing), str(tmp_path / "out")], capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode != 0 and "fewer than the 5 objects" in r.stderr
    assert not (tmp_path / "out").exists()


def test_the_planner_defaults_to_the_sim_fine_tuned_model():
    """The clutter planner's default checkpoint is models/gpd_lenet_15_sim.pt: the shipped
    model's network, hand and images, fine-tuned on two sim-labelled datasets held out by scene;
    ``gpd detect`` keeps the shipped model."""
    from gpd.scoring.checkpoint import load_checkpoint
    from gpd.shipped import shipped_model_path, sim_model_path
    from gpd.sim.planners import planner_from_name, sim_config

    path = sim_model_path()
    if not os.path.isfile(path):
        pytest.fail(f"the planner's model {path} is missing")
    assert os.path.basename(path) == "gpd_lenet_15_sim.pt" and path != shipped_model_path()
    sim, shipped = load_checkpoint(path), load_checkpoint(shipped_model_path())
    assert sim.image_config == shipped.image_config and sim.hand == shipped.hand
    sim.check_compatible(sim_config().image, sim_config().hand)
    t = sim.training
    # two stages, each held out by scene: stage 1 from the shipped model, stage 2 from stage 1
    assert os.path.basename(t["init"]) == "gpd_lenet_15_sim.pt" and t["split"] == "object"
    stage1 = t["init_training"]
    assert os.path.basename(stage1["init"]) == "gpd_lenet_15.pt" and stage1["split"] == "object"
    for stage in (t, stage1):
        assert stage["dataset"]["counts"]["exemplars"] == sum(stage["counts"].values())
    assert t["dataset"] != stage1["dataset"]
    planner = planner_from_name("gpd", np.random.default_rng(0))
    for a, b in zip(planner.scorer.checkpoint.model.state_dict().values(), sim.model.state_dict().values()):
        assert np.array_equal(a.numpy(), b.numpy())
    assert any(not np.array_equal(a.numpy(), b.numpy()) for a, b in
               zip(sim.model.state_dict().values(), shipped.model.state_dict().values()))


def test_labelled_scenes_keep_pybullets_shapes_unless_asked_for_the_fine_ones(monkeypatch):
    """label_scene builds its world with LABEL_PHYSICS, pybullet's own V-HACD settings (0.0025,
    100,000 voxels), the shapes the shipped sim model's labels were made on, while the benchmark's
    default physics is the finer one; ``shapes="fine"`` labels on the benchmark's."""
    import gpd.sim.world as world
    from gpd.sim.labels import LABEL_PHYSICS, label_scene

    assert (LABEL_PHYSICS.vhacd_concavity, LABEL_PHYSICS.vhacd_resolution) == (0.0025, 100_000)
    assert (world.ObjectPhysics().vhacd_concavity, world.ObjectPhysics().vhacd_resolution) == (0.0005, 1_000_000)
    built = []

    class Stop(Exception):
        pass

    def recording_world(physics=None, **kw):
        built.append(physics)
        raise Stop

    monkeypatch.setattr(world, "SimWorld", recording_world)
    box = trimesh.creation.box(extents=(0.04, 0.05, 0.06))
    with pytest.raises(Stop):
        label_scene(0, [(f"box{i}", box) for i in range(5)], SimLabelConfig(), seed=0)
    with pytest.raises(Stop):
        label_scene(0, [(f"box{i}", box) for i in range(5)], SimLabelConfig(shapes="fine"), seed=0)
    assert built == [LABEL_PHYSICS, world.ObjectPhysics()]


def test_shards_from_before_the_shapes_option_resume_as_pybullet_shapes(monkeypatch):
    """A shard whose stored settings predate ``SimLabelConfig.shapes`` was labelled on pybullet's
    shapes: a rerun with those keeps it, a rerun with the fine shapes relabels it."""
    import dataclasses
    from types import SimpleNamespace

    import gpd.dataset.shards as shards
    from gpd.sim.labels import _finished, _settings
    from gpd.sim.world import FINE_VHACD_CONCAVITY

    def serve(settings):
        """Every shard path reads as a finished shard holding ``settings`` (as they are now)."""
        stored = json.dumps(settings)
        monkeypatch.setattr(shards, "finished_shard", lambda path: SimpleNamespace(attrs={"settings": stored}))

    old = _settings(SimLabelConfig(), 3, "m", "w")
    del old["sim_labels"]["shapes"], old["physics"]
    serve(old)
    assert _finished("x.h5", _settings(SimLabelConfig(), 3, "m", "w")) is not None
    assert _finished("x.h5", _settings(SimLabelConfig(shapes="fine"), 3, "m", "w")) is None
    assert _finished("x.h5", _settings(SimLabelConfig(), 4, "m", "w")) is None
    assert "shapes" in dataclasses.asdict(SimLabelConfig())
    # the settings name the physics itself, so a later change of the fine shapes' constants relabels
    fine = _settings(SimLabelConfig(shapes="fine"), 3, "m", "w")
    assert fine["physics"]["vhacd_concavity"] == FINE_VHACD_CONCAVITY
    serve(fine)
    assert _finished("x.h5", fine) is not None
    fine["physics"]["vhacd_concavity"] = 0.001
    assert _finished("x.h5", fine) is None


def test_fit_labels_say_whether_the_target_stays_clear_of_the_open_pads():
    """Boxes 40 and 78 mm across standing on the table (the width oracle's fixture): a top-down
    hand centred on the narrow one reaches 20 mm out, 10 mm off its middle 30 mm, both clear of the
    pads (label 1); centred on the wide one its sides are 39 mm out, at the pads (label 0); a hand
    over nothing has no target and fits. The images, poses and scores are the hands' own."""
    from types import SimpleNamespace

    from gpd.sim.execute import PAD_REACH
    from fixtures import pad_reach_boxes
    from gpd.sim.labels import _fit_labels
    from gpd.types import Grasps

    narrow, wide, T = pad_reach_boxes()
    world = SimpleNamespace(meshes_in_world=lambda: [narrow, wide],
                            objects=[SimpleNamespace(name="narrow"), SimpleNamespace(name="wide")])
    grasps = Grasps(T_cloud_hand=T, width=np.array([0.04, 0.04, 0.078, 0.0]), score=np.array([0.9, 0.8, 0.7, 0.6]),
                    sample=T[:, :3, 3].copy(), antipodal=np.full(4, -1, np.int8))
    images = np.arange(4, dtype=np.uint8)[:, None, None, None] * np.ones((4, 15, 60, 60), np.uint8)
    f = SimpleNamespace(grasps=grasps, images=images, overlap=np.full(4, 0.02))
    parts = {k: [] for k in ("images", "labels", "T", "width", "state")}
    trials = []
    _fit_labels(world, f, np.array([3, 2, 1, 0]), ["random", "random", "top", "top"], 1, 2, False, parts, trials)
    assert PAD_REACH == 0.0385
    np.testing.assert_array_equal(np.concatenate(parts["labels"]), [1, 0, 1, 1])
    assert [t["target"] for t in trials] == [None, "wide", "narrow", "narrow"]
    assert [t["reach"] for t in trials] == [None, pytest.approx(0.039), pytest.approx(0.03), pytest.approx(0.02)]
    assert [t["success"] for t in trials] == [True, False, True, True] and {t["state"] for t in trials} == {1}
    np.testing.assert_array_equal(np.concatenate(parts["images"])[:, 0, 0, 0], [3, 2, 1, 0])
    np.testing.assert_array_equal(np.concatenate(parts["T"]), T[[3, 2, 1, 0]])
    np.testing.assert_array_equal(np.concatenate(parts["width"]), [0.0, 0.078, 0.04, 0.04])


def test_fit_label_scenes_execute_nothing(monkeypatch):
    """A scene with ``label="fit"``: no hand is executed (the world is only looked at, the
    planner's own hands included), every exemplar's label is its trial's reach test, and each
    state after the first has one object fewer (taken away at random)."""
    import gpd.sim.execute as execute
    from gpd.sim.execute import PAD_REACH
    from gpd.sim.labels import label_scene

    def refuse(*args, **kwargs):
        raise AssertionError("a fit label executed a grasp")

    monkeypatch.setattr(execute, "execute_grasp", refuse)
    boxes = [(f"box{i}", trimesh.creation.box(extents=(0.03, 0.035 + 0.01 * i, 0.05))) for i in range(5)]
    res = label_scene(0, boxes, SimLabelConfig(scene="packed", objects=3, states=2, random=6, top=2, planner=3, label="fit"),
                      seed=1)
    assert len(res.labels) == len(res.trials) > 0
    assert {t["picked_by"] for t in res.trials} == {"random", "top", "planner"}
    reach = [t["reach"] for t in res.trials]
    assert [bool(v) for v in res.labels] == [r is None or r < PAD_REACH for r in reach]
    assert [t["success"] for t in res.trials] == [bool(v) for v in res.labels]
    assert set(res.state.tolist()) <= {0, 1} and len(res.T_world_camera) == len(set(res.state.tolist()))


def test_planner_hands_beyond_the_planners_top_k_extend_its_order():
    """Asked for more of the planner's own hands than the 10 it ranks by default, a scene gets
    them, and the first ones are those a smaller request gets, in the same order (the planner's
    first grasp, and every random draw, unchanged)."""
    from gpd.sim.labels import label_scene

    boxes = [(f"box{i}", trimesh.creation.box(extents=(0.03, 0.035 + 0.01 * i, 0.05))) for i in range(5)]
    few, many = (label_scene(0, boxes, SimLabelConfig(scene="packed", objects=3, states=2, random=0, top=0, planner=k,
                                                      label="fit"), seed=1) for k in (3, 30))

    def planned(res):
        by_state = {}
        for t, T in zip(res.trials, res.T_world_hand):
            by_state.setdefault(t["state"], []).append(T)
        return by_state

    a, b = planned(few), planned(many)
    assert sorted(a) == sorted(b)
    assert max(len(v) for v in b.values()) > 10
    for state in a:
        assert len(a[state]) == min(3, len(b[state]))
        np.testing.assert_array_equal(np.array(a[state]), np.array(b[state][:3]))
