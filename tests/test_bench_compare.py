"""gpd bench compare (gpd.bench.clutter.compare_results) on hand-made clutter results with known
answers: the pooled rates, the rounds played differently and what they held, and the paired
bootstrap's interval."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from gpd.bench.clutter import compare_results, format_comparison
from gpd.errors import GpdInputError

GPD = os.path.join(os.path.dirname(sys.executable), "gpd")


def _attempt(ok: bool, x: float = 0.0) -> dict:
    T = np.eye(4)
    T[0, 3] = x
    return {"planned": True, "success": ok, "failure": None if ok else "slipped", "T_world_hand": T.tolist()}


def _round(index: int, outcomes, objects: int = 5, x: float = 0.0, end: str = "cleared") -> dict:
    attempts = [_attempt(ok, x + 0.01 * i) for i, ok in enumerate(outcomes)]
    attempts.append({"planned": False, "success": False})  # an empty plan: not an attempt
    return {"index": index, "objects": [f"o{i}" for i in range(objects)], "attempts": attempts,
            "removed": [f"o{i}" for i, ok in enumerate(o for o in outcomes if o)], "fell_out": [], "end": end,
            "seconds": 1.0}


def _result(rounds_by_seed: dict) -> dict:
    return {"protocol": {}, "per_seed": [{"seed": s, "rounds": rs} for s, rs in rounds_by_seed.items()]}


def _base():
    return _result({0: [_round(0, [True, True, False]), _round(1, [True, True])],
                    1: [_round(0, [True, False, False]), _round(1, [True, True, True, True])]})


def test_counts_and_rates_are_exact():
    """Base: 12 attempts, 9 lifted, 9 of 20 removed. Other plays seed 1 round 0 differently
    (a new pose, 2 of 3 lifted instead of 1): one round changed, GSR 10/12 against 9/12."""
    base, other = _base(), _base()
    other["per_seed"][1]["rounds"][0] = _round(0, [True, True, False], x=0.5)
    c = compare_results(base, other, ("A", "B"), resamples=500)
    assert c["rounds"] == 4 and c["rounds_changed"] == 1
    assert c["gsr"] == [9 / 12, 10 / 12] and c["dr"] == [9 / 20, 10 / 20]
    assert c["gsr_diff"] == pytest.approx(1 / 12) and c["dr_diff"] == pytest.approx(1 / 20)
    assert c["in_changed_rounds"] == [{"attempts": 3, "successes": 1, "removed": 1, "objects": 5},
                                      {"attempts": 3, "successes": 2, "removed": 2, "objects": 5}]
    lo, hi = c["gsr_diff_ci"]
    assert 0.0 <= lo <= c["gsr_diff"] <= hi  # other is never worse in any round, so no draw has it below
    assert c["p_gsr_not_better"] > 0  # draws without the changed round tie
    text = format_comparison(c)
    assert "4 rounds, 1 played differently" in text and "A 75.0, B 83.3" in text and "lifted 1 of 3" in text


def test_the_same_run_differs_by_nothing():
    c = compare_results(_base(), _base(), resamples=200)
    assert c["rounds_changed"] == 0 and c["gsr_diff"] == 0.0 and c["gsr_diff_ci"] == [0.0, 0.0]
    assert c["dr_diff_ci"] == [0.0, 0.0] and c["p_gsr_not_better"] == 1.0
    assert c["in_changed_rounds"][0] == {"attempts": 0, "successes": 0, "removed": 0, "objects": 0}


def test_a_change_in_the_end_alone_counts_as_played_differently():
    base, other = _base(), _base()
    other["per_seed"][0]["rounds"][1]["end"] = "no_grasp"
    assert compare_results(base, other, resamples=10)["rounds_changed"] == 1


def test_an_improvement_in_every_round_has_an_interval_above_zero():
    """Other lifts one more object in every one of 40 rounds of 4 attempts: every draw has it
    ahead, so the whole interval is above 0 and no draw has it not better."""
    base = _result({s: [_round(r, [True, True, False, False]) for r in range(10)] for s in range(4)})
    other = _result({s: [_round(r, [True, True, True, False], x=1.0) for r in range(10)] for s in range(4)})
    c = compare_results(base, other, resamples=2000)
    assert c["rounds_changed"] == 40 and c["gsr_diff"] == pytest.approx(0.25)
    assert c["gsr_diff_ci"] == pytest.approx([0.25, 0.25]) and c["p_gsr_not_better"] == 0.0


def test_the_bootstrap_is_reproducible_and_its_interval_holds_the_difference():
    rng = np.random.default_rng(7)
    base = _result({s: [_round(r, list(rng.random(4) < 0.8)) for r in range(10)] for s in range(5)})
    other = _result({s: [_round(r, list(rng.random(4) < 0.85), x=1.0) for r in range(10)] for s in range(5)})
    one = compare_results(base, other, resamples=3000, rng=np.random.default_rng(3))
    two = compare_results(base, other, resamples=3000, rng=np.random.default_rng(3))
    assert one == two
    lo, hi = one["gsr_diff_ci"]
    assert lo < one["gsr_diff"] < hi and hi - lo > 0.02


def test_runs_of_other_rounds_are_refused():
    other = _base()
    other["per_seed"][1]["rounds"][1]["index"] = 2
    with pytest.raises(GpdInputError, match="B.json: holds other rounds than A.json"):
        compare_results(_base(), other, ("A.json", "B.json"))
    with pytest.raises(GpdInputError, match="no rounds"):
        compare_results(_result({0: []}), _result({0: []}))
    with pytest.raises(ValueError, match="resamples"):
        compare_results(_base(), _base(), resamples=0)


def test_cli_bench_compare(tmp_path):
    base, other = _base(), _base()
    other["per_seed"][1]["rounds"][0] = _round(0, [True, True, False], x=0.5)
    a, b, out = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "cmp.json"
    a.write_text(json.dumps(base))
    b.write_text(json.dumps(other))
    r = subprocess.run([GPD, "bench", "compare", str(a), str(b), "--resamples", "500", "--json", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "4 rounds, 1 played differently" in r.stdout
    saved = json.loads(out.read_text())
    assert saved == compare_results(base, other, (str(a), str(b)), resamples=500, rng=np.random.default_rng(0))
    r = subprocess.run([GPD, "bench", "compare", str(a), str(tmp_path / "missing.json")], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "missing.json" in r.stderr
