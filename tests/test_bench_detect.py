"""gpd bench detect: the scene labeller, the pybullet settle and a tiny end-to-end run."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from gpd.bench.detect import add_bench_detect_parser, label_detections, precision_at
from gpd.types import Grasps, HandGeometry

ROOT = Path(__file__).resolve().parents[1]
YCB_MESH = ROOT.parent / "shared" / "data" / "meshes" / "ycb" / "061_foam_brick.ply"


def _box(extents, centre):
    import trimesh

    box = trimesh.creation.box(extents)
    box.apply_translation(centre)
    return box


def _table(centre_xy=(0.0, 0.0), size=0.6):
    from gpd.graspcnn.render import table_box

    return table_box(centre_xy, size, 0.15)


def _top_down_hand(base_z: float, sample) -> Grasps:
    """A hand approaching straight down (approach -z), closing along x; axis = approach x
    binormal = -y."""
    T = np.eye(4)
    T[:3, 0] = (0.0, 0.0, -1.0)
    T[:3, 1] = (1.0, 0.0, 0.0)
    T[:3, 2] = (0.0, -1.0, 0.0)
    T[:3, 3] = (0.0, 0.0, base_z)
    return Grasps(T[None], np.array([0.04]), np.array([np.nan]), np.asarray(sample, dtype=np.float64)[None],
                  np.array([-1], np.int8), frame="world")


def test_detection_labeller_agrees_with_dataset_labeller():
    from gpd.dataset.build import detection_config
    from gpd.dataset.labels import ground_truth_labels
    from gpd.dataset.render import render_view, views_around
    from gpd.pipeline import find_candidates

    box = _box((0.04, 0.06, 0.08), (0.0, 0.0, 0.04))
    rng = np.random.default_rng(3)
    T = views_around(np.array([0.0, 0.0, 0.04]), rng, 1, distance=(0.5, 0.6), elevation_deg=(30.0, 60.0))[0]
    view = render_view([box], T, rng)
    config = detection_config(samples=20)
    grasps = find_candidates(view.cloud, config, rng, label=False).grasps
    assert len(grasps) > 10
    far_table = _table((10.0, 10.0), 0.6)
    labels, index = label_detections(grasps, [box], far_table, np.random.default_rng(7), config.hand, config.antipodal)
    expected = ground_truth_labels(grasps, [box, far_table], np.random.default_rng(7), config.hand, config.antipodal)
    assert labels.dtype == np.int8 and labels.shape == (len(grasps),)
    np.testing.assert_array_equal(labels, expected)
    assert 0 < labels.sum() < len(labels)  # both kinds present: the comparison means something
    np.testing.assert_array_equal(index, np.zeros(len(grasps)))  # every sample lies on the box


def test_analytic_hand_on_a_box_on_the_table():
    hand = HandGeometry()
    box = _box((0.04, 0.06, 0.08), (0.0, 0.0, 0.04))  # on the table, top at z = 0.08
    table = _table()
    sample = (0.02, 0.0, 0.05)  # on the box's +x face
    # base 1 cm above the top: the fingers (6 cm) close across the 4 cm side from z = 0.03 up
    good = _top_down_hand(0.09, sample)
    labels, index = label_detections(good, [box], table, np.random.default_rng(0), hand)
    assert labels.tolist() == [1] and index.tolist() == [0]
    # the same hand lowered by 7 cm: the fingertips are 4 cm inside the table
    low = _top_down_hand(0.02, sample)
    labels, index = label_detections(low, [box], table, np.random.default_rng(0), hand)
    assert labels.tolist() == [0] and index.tolist() == [0]
    # a neighbour where the +x finger goes (x in [0.05, 0.06]): negative too
    neighbour = _box((0.03, 0.03, 0.03), (0.07, 0.0, 0.015))
    labels, index = label_detections(good, [box, neighbour], table, np.random.default_rng(0), hand)
    assert labels.tolist() == [0] and index.tolist() == [0]
    # a sample point on the table is on no object
    on_table = _top_down_hand(0.09, (0.2, 0.2, 0.0))
    assert label_detections(on_table, [box], table, np.random.default_rng(0), hand)[1].tolist() == [-1]


def test_settle_pile_of_two_boxes_is_reproducible_and_at_rest():
    pytest.importorskip("pybullet")
    import open3d as o3d

    from gpd.bench.scenes import settle_pile, transformed_mesh

    boxes = [_box((0.04, 0.06, 0.08), (0.0, 0.0, 0.0)), _box((0.05, 0.05, 0.03), (0.0, 0.0, 0.0))]
    first = settle_pile(boxes, np.random.default_rng(11))
    second = settle_pile(boxes, np.random.default_rng(11))
    assert all(T is not None for T in first)
    for a, b in zip(first, second):
        assert np.array_equal(a, b)
    world = [transformed_mesh(m, T) for m, T in zip(boxes, first)]
    for k, mesh in enumerate(world):
        R = first[k][:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9)
        lowest = float(mesh.vertices[:, 2].min())
        if abs(lowest) <= 0.002:
            continue  # on the table
        # otherwise it leans on the other box: its lowest vertex touches that box's surface
        other = world[1 - k]
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(np.asarray(other.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(other.faces, np.uint32)))
        low = mesh.vertices[np.argmin(mesh.vertices[:, 2])][None].astype(np.float32)
        assert float(scene.compute_distance(o3d.core.Tensor(low)).numpy()[0]) <= 0.002, f"box {k} floats"
        assert lowest > -0.002
    # the resting poses differ from seed to seed
    other_seed = settle_pile(boxes, np.random.default_rng(12))
    assert not np.allclose(other_seed[0], first[0])


def test_single_object_scene_rests_on_the_table():
    pytest.importorskip("pybullet")
    from gpd.bench.scenes import single_object_scene, transformed_mesh

    box = _box((0.03, 0.05, 0.07), (0.01, -0.02, 0.03))  # any frame
    T = single_object_scene(box, np.random.default_rng(0))
    z = transformed_mesh(box, T).vertices[:, 2]
    assert abs(z.min()) <= 0.002


def test_precision_at():
    labels = np.array([1, 0, 1, 1, 0, 0], np.int8)
    assert precision_at(labels, 1) == 1.0
    assert precision_at(labels, 5) == pytest.approx(3 / 5)
    assert precision_at(labels, 10) == pytest.approx(3 / 6)
    assert precision_at(labels[:0], 5) is None


def _bench_detect_registered() -> bool:
    from gpd.cli import build_parser

    def sub_choices(parser):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                return action.choices
        return {}

    bench = sub_choices(build_parser()).get("bench")
    return bench is not None and "detect" in sub_choices(bench)


def _run_bench_detect(argv: list[str], via_main: bool = True) -> int:
    """Through ``gpd.cli.main`` once ``gpd bench detect`` is registered there (errors: status 2),
    else (or with ``via_main=False``) through a parser of its own (errors raise)."""
    if via_main and _bench_detect_registered():
        from gpd.cli import main

        return main(["bench", "detect", *argv])
    parser = argparse.ArgumentParser()
    add_bench_detect_parser(parser.add_subparsers())
    args = parser.parse_args(["detect", *argv])
    return args.func(args)


@pytest.mark.skipif(not YCB_MESH.is_file(), reason="the YCB test meshes are not in ../shared/data/meshes")
def test_bench_detect_command_end_to_end(tmp_path, capsys):
    pytest.importorskip("pybullet")
    listing = tmp_path / "meshes.txt"
    listing.write_text(f"{YCB_MESH}\n")
    out = tmp_path / "bench.json"
    rc = _run_bench_detect(["--meshes", str(listing), "--scenes", "1", "--objects-per-scene", "1", "--samples", "20",
                            "--scorers", "antipodal", "--table-plane", "--seed", "1", "--json", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "antipodal" in text and "P@1" in text
    res = json.loads(out.read_text())
    assert res["settings"]["kind"] == "single" and res["settings"]["scenes"] == 1
    assert res["settings"]["samples"] == {"antipodal": 20} and res["settings"]["model"] is None
    (scene,) = res["scenes"]
    assert scene["objects"] == ["061_foam_brick"] and scene["points"] > 0
    assert np.asarray(scene["T_world_camera"]).shape == (4, 4)
    run = scene["scorers"]["antipodal"]
    assert set(run) >= {"found", "labels", "object_index", "hits_table", "scores", "precision", "detect_s", "label_s"}
    assert len(run["labels"]) == len(run["object_index"]) == len(run["scores"]) == run["found"] <= 10
    overall = res["overall"]["scorers"]["antipodal"]
    for k in ("precision@1", "precision@5", "precision@10"):
        v = overall[k]
        if run["found"]:
            assert 0.0 <= v <= 1.0
        else:
            assert v is None and overall["no_grasp"] == 1
    for v in run["precision"].values():
        assert v is None or 0.0 <= v <= 1.0
    assert overall["detect_s_per_scene"] > 0 and res["overall"]["render_s_per_scene"] > 0
    assert 0.0 <= overall["objects_with_positive"] <= 1.0


def test_bench_detect_rejects_bad_options(tmp_path):
    from gpd.errors import GpdInputError

    with pytest.raises(GpdInputError, match="--scenes"):
        _run_bench_detect(["--meshes", str(tmp_path), "--scenes", "0", "--scorers", "antipodal"], via_main=False)
    with pytest.raises(GpdInputError, match="does not exist"):
        _run_bench_detect(["--meshes", str(tmp_path / "missing"), "--scorers", "antipodal"], via_main=False)
    with pytest.raises(GpdInputError, match="--model"):
        _run_bench_detect(["--meshes", str(tmp_path), "--model", "x.pt", "--scorers", "antipodal"], via_main=False)
    with pytest.raises(GpdInputError, match="--json"):
        _run_bench_detect(["--meshes", str(tmp_path), "--json", str(tmp_path / "no" / "x.json")], via_main=False)


def test_pybullet_is_imported_only_when_a_pile_is_settled():
    """pybullet is the optional `sim` extra: importing the bench modules (and the CLI) must not
    load it."""
    import subprocess
    import sys

    code = ("import sys, gpd.cli, gpd.bench.detect, gpd.bench.scenes; gpd.cli.build_parser(); "
            "print('pybullet' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stdout + out.stderr
