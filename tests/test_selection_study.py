"""experiments/sim_selection_study.py's report on a hand-made set of trials (no simulation)."""
from fixtures import load_experiment


def _study():
    return load_experiment("sim_selection_study")


def _trial(scene, target, width, depth, success, unseen=0.0, face=0.0, picked_by=("random",)):
    features = {k: 0.0 for k in ("count", "overlap", "offset", "span", "score", "observed", "true", "angle_deg",
                                 "height", "utility", "unseen_final", "view_cos", "unseen_long", "face_unseen_long")}
    features.update(width=width, contact_depth=depth, unseen=unseen, face_unseen=face, score=0.8)
    return {"scene": scene, "picked_by": list(picked_by), "success": success, "failure": None if success else "slipped",
            "target": target, "shortfall": 0.0, "opening": width, "touched": [], **features}


def test_width_depth_table_counts_first_tier_hands_and_names_the_worst_object(capsys):
    study = _study()
    trials = [
        _trial(0, "cup", 0.060, 0.004, False), _trial(0, "cup", 0.062, 0.0045, False),
        _trial(1, "box", 0.058, 0.004, True), _trial(1, "cup", 0.060, 0.007, False),
        _trial(2, "can", 0.030, 0.004, True), _trial(2, "can", 0.030, 0.020, True),
        _trial(2, "can", 0.060, 0.002, False),                 # under the first tier's depth: not in the table
        _trial(3, "cup", 0.060, 0.004, False, unseen=0.5),     # unseen: not in the first tier
        _trial(3, "cup", 0.060, 0.004, False, picked_by=("best score",)),  # not drawn uniformly
    ]
    study.report(trials, {})
    out = capsys.readouterr().out
    table = out[out.index("by width and depth"):]
    narrow = next(line for line in table.splitlines() if line.strip().startswith("under 55 mm"))
    wide = next(line for line in table.splitlines() if line.strip().startswith("55 mm or more"))
    assert "3-5 mm 1/1 (100%)" in narrow and "5-10 mm -" in narrow and "10 mm+ 1/1 (100%)" in narrow
    assert "most failures" not in narrow
    assert "3-5 mm 1/3 (33%)" in wide and "5-10 mm 0/1 (0%)" in wide and "10 mm+ -" in wide
    assert wide.endswith("most failures on one object in one scene: cup in scene 0, 2 of 3")
    assert "uniform sample: 3/8 (38%)" in out
