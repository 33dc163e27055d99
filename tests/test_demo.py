"""End to end: `gpd demo` on the built-in synthetic scene and `gpd candidates` on a real cloud."""
import functools
import json
from pathlib import Path

import numpy as np
from fixtures import run_gpd

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "clouds"


_gpd = functools.partial(run_gpd, timeout=300)


def test_demo_detects_grasps_reproducibly(tmp_path):
    outs = []
    for name in ("a", "b"):
        r = _gpd("demo", "--out-dir", str(tmp_path / name), cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        outs.append(json.loads((tmp_path / name / "grasps.json").read_text()))
        html = (tmp_path / name / "view.html").read_text()
        assert "<canvas" in html and "http://" not in html and "https://" not in html
    a, b = outs
    assert len(a["grasps"]) == 10  # the default top 10
    assert [g["pose"] for g in a["grasps"]] == [g["pose"] for g in b["grasps"]]  # same seed, same grasps
    assert [g["rank"] for g in a["grasps"]] == list(range(1, 11))
    utilities = [g["utility"] for g in a["grasps"]]
    assert utilities == sorted(utilities, reverse=True)
    for g in a["grasps"]:
        R = np.array(g["pose"])[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.allclose(R[:, 0], g["approach"]) and 0 <= g["width"] <= 0.1
        assert 0.0 <= g["score"] <= 1.0
    # the demo samples only above the table plane (z = 0 in the scene frame)
    assert min(g["sample"][2] for g in a["grasps"]) > 0.005
    assert "rank" in r.stdout and "candidates" in r.stdout


def test_demo_scene_is_deterministic():
    from gpd.synthetic import demo_scene

    a, _ = demo_scene(np.random.default_rng(4))
    b, _ = demo_scene(np.random.default_rng(4))
    assert a.points.tobytes() == b.points.tobytes() and len(a) > 10000


def test_candidates_on_a_real_cloud(tmp_path):
    cloud = SHARED / "gpd" / "krylon.pcd"
    assert cloud.exists(), f"shared data missing: {cloud} (the tests read ../shared/data)"
    out = tmp_path / "krylon.json"
    r = _gpd("candidates", str(cloud), "--samples", "40", "--seed", "2", "-o", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    data = json.loads(out.read_text())
    assert data["frame"] == "cloud" and data["convention"].startswith("gpd")
    assert len(data["grasps"]) > 20
    assert {"preprocess", "search"} <= set(data["timing_s"])
    assert data["config"]["search"]["num_samples"] == 40


def test_config_yaml_round_trip(tmp_path):
    from gpd.config import Config, load_yaml

    r = _gpd("config", cwd=tmp_path)
    assert r.returncode == 0
    path = tmp_path / "c.yaml"
    path.write_text(r.stdout)
    assert load_yaml(str(path)) == Config()
    path.write_text("search:\n  num_samples: abc\n")
    r = _gpd("candidates", "x.pcd", "--config", str(path), cwd=tmp_path)
    assert r.returncode == 2 and str(path) in r.stderr and "Traceback" not in r.stderr


def test_obstacle_mesh_removes_hands_through_it(tmp_path):
    """A wall mesh placed across the plate's open side: no returned hand may touch it."""
    import trimesh

    from fixtures import plate_cloud
    from gpd.sampling.collision import FclHandChecker
    from gpd.types import HandGeometry

    cloud = plate_cloud()
    np.savez(tmp_path / "plate.npz", points=cloud.points, normals=cloud.normals,
             camera_positions=cloud.camera_positions, seen_by=cloud.seen_by)
    wall = trimesh.creation.box((0.3, 0.3, 0.01))
    wall.apply_translation((0, 0, 0.12))  # a lid 2 cm above the plate's top edge
    wall.export(tmp_path / "wall.stl")
    outs = {}
    for name, extra in (("free", []), ("walled", ["--obstacle", str(tmp_path / "wall.stl")])):
        r = _gpd("candidates", str(tmp_path / "plate.npz"), "--samples", "60", "--voxel-size", "0",
                 "-o", str(tmp_path / f"{name}.json"), *extra, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        outs[name] = np.array([g["pose"] for g in json.loads((tmp_path / f"{name}.json").read_text())["grasps"]])
    checker = FclHandChecker(HandGeometry(), meshes=[wall])
    assert checker.in_collision(outs["free"]).any()  # without the obstacle some hands go through the lid
    assert not checker.in_collision(outs["walled"]).any()
    assert 0 < len(outs["walled"]) < len(outs["free"])
