"""``gpd bench clutter``'s object pool and contingencies (the command is in :mod:`gpd.bench.commands`).

Protocols (benchmarks.md sections 2-3): ``--protocol vgn`` (5 objects, pile or packed, GIGA's
single side view or VGN's six views; GSR and DR over rounds and seeds) and ``--protocol paper``
(10 objects poured into a tray; the paper's four contingencies: ``active`` wrist-camera sweep,
``passive`` two fixed cameras, ``no-selection`` (random accepted grasp) and ``no-classification``
(the antipodal scorer with the selection heuristics)).
"""
from __future__ import annotations

import numpy as np

from ..sim.hand import PANDA_MAX_OPENING

#: the paper's contingencies: (planner, cameras)
CONTINGENCIES = {"active": ("gpd", "active"), "passive": ("gpd", "passive"),
                 "no-selection": ("random", "active"), "no-classification": ("antipodal", "active")}


def pool_width(protocol: str, max_width: float) -> float:
    """The widest object, metres across at its narrowest and at full size, that a protocol's
    scenes take by default (``max_width``: the widest the planner grasps, metres).

    * ``"paper"``: ``max_width``. The paper's Baxter gripper opened 3-7 cm, so each of its 27
      objects had a side it could close on; its tray holds them at full size. An object the
      planner's width limit rules out at every orientation is left out of the pool rather than
      failed on three times.
    * ``"vgn"``: the Panda's opening (:data:`PANDA_MAX_OPENING`), as every run before the paper's
      rule: VGN's scenes scale the objects down (0.8-1.0 in piles, 0.7-0.9 packed) and its
      published object sets carry no such rule.
    """
    if protocol == "paper":
        return float(max_width)
    if protocol == "vgn":
        return PANDA_MAX_OPENING
    raise ValueError(f"pool_width: unknown protocol {protocol!r}: paper or vgn")


def object_pool(paths, max_width: float = PANDA_MAX_OPENING, report=None) -> list:
    """(name, mesh) of each loadable mesh that a hand opening ``max_width`` metres can span (the
    smallest extent of its oriented bounding box, at full size; limit inclusive); the others are
    reported through ``report(path, why)``."""
    from ..dataset.meshes import MeshSkipped, load_mesh

    pool = []
    for p in paths:
        try:
            m = load_mesh(p)
        except MeshSkipped as e:
            if report:
                report(p, str(e))
            continue
        try:
            smallest = float(min(m.mesh.bounding_box_oriented.primitive.extents))
        except Exception:
            smallest = float(min(m.mesh.extents))
        if smallest > max_width:
            if report:
                report(p, f"{smallest * 1000:.1f} mm across at its narrowest: wider than the pool's limit of "
                          f"{max_width * 1000:g} mm")
            continue
        pool.append((m.name, m.mesh))
    return pool


#: Result keys that :func:`merge_results` does not compare: what each run holds for itself (its
#: seeds and rounds, their totals), where it read the objects from (``objects``, the skipped
#: meshes' paths), the model's and the fit model's paths (compared by file name; different checkouts put it in
#: different places) and how many processes played the rounds (``workers``: the rounds are the
#: same).
RUN_KEYS = ("per_seed", "overall", "seeds", "objects", "skipped_meshes", "model", "fit_model", "merged_from", "workers")


#: Settings a results file holds only since a later version, with the value that every run made
#: before then had: a file without the key is compared as if it held that value, so a long
#: benchmark begun before the key existed still merges with the seeds run after.
#: ``pool_width``: every earlier pool took what the Panda's opening spans; ``search_floor``: off;
#: ``first_round``: every earlier run began at round 0; ``thin_last``, ``far_shift``, ``max_mirror_span``,
#: ``depth_every_tier``, ``slide_when_empty``, ``max_round_lean`` and ``min_span``: off; ``reflections``: none; ``score_fitted``, ``hidden_width``, ``round_width``, ``cluster``, ``max_lever``, ``max_pad_tilt``, ``rim`` and the fit model (``fit_model``, ``min_fit``, ``prefer_fit``): off;
#: ``success_opening``: VGN's 8 mm; ``physics``: the objects' physics every
#: earlier run had (:class:`gpd.sim.world.ObjectPhysics` as it was then, written out here so that a
#: later change of its defaults does not change what an old file is taken to hold).
ADDED_KEYS = {"pool_width": PANDA_MAX_OPENING, "search_floor": None, "first_round": 0, "thin_last": None, "far_shift": None,
              "max_mirror_span": None, "depth_every_tier": False, "slide_when_empty": None, "max_round_lean": None, "min_span": None,
              "reflections": [], "score_fitted": False, "success_opening": 0.008, "hidden_width": None, "round_width": False,
              "cluster": False, "max_lever": None, "max_pad_tilt": None, "rim": None, "fit_model": None, "min_fit": None,
              "prefer_fit": None,
              "physics": {"mass": 0.1, "lateral_friction": 0.8, "rolling_friction": 0.005, "spinning_friction": 0.005,
                          "restitution": 0.0, "collision": "auto", "convex_fill": 0.9, "vhacd_resolution": 100_000,
                          "vhacd_concavity": 0.0025}}


def read_results(path: str) -> dict:
    """A results JSON written by ``gpd bench clutter --json``; GpdInputError naming ``path`` when
    it is missing, unreadable, or not such a file."""
    from ..errors import GpdInputError
    from ..io.grasps import read_json

    res = read_json(path, "results file of gpd bench clutter")
    if not isinstance(res, dict) or not isinstance(res.get("per_seed"), list) or "protocol" not in res:
        raise GpdInputError(f"{path}: not the results of gpd bench clutter (no protocol and per_seed)")
    return res


def merge_results(results: list[dict], names: list[str]) -> dict:
    """One result from runs of ``gpd bench clutter`` on disjoint seeds, or on disjoint blocks of
    rounds of the same seeds (``--first-round``) (``results``, read from the files ``names``):
    every setting equal (all keys but :data:`RUN_KEYS`, the round range and the per-seed rounds
    count; the model by file name; a key of :data:`ADDED_KEYS` that a file lacks as the value it
    had then), each seed's rounds together in round order and the seeds in seed order, each seed's
    summary and the totals, mean and standard deviation over all the seeds recomputed
    (:func:`gpd.sim.clutter.summarise`, :func:`gpd.sim.clutter.overall_summary`), so that a 5-seed
    benchmark of 100 rounds can run as several processes, on several machines or in several
    sessions. Every seed must end with the same rounds, one unbroken range (``first_round``,
    ``rounds_per_seed`` of the result). GpdInputError naming the file and the first setting that
    differs, a round (seed and index) run twice, or the seeds whose rounds differ."""
    import os

    from ..errors import GpdInputError
    from ..sim.clutter import overall_summary, summarise

    if len(results) != len(names) or not results:
        raise ValueError("merge_results: need one name per result, and at least one")
    results = [{**ADDED_KEYS, **res} for res in results]  # files older than a key: its value then
    block = set(RUN_KEYS) | {"first_round", "rounds_per_seed"}  # each file's own range of rounds
    first, owner, rounds = results[0], {}, {}
    for res, name in zip(results, names):
        for k in sorted((set(first) | set(res)) - block, key=lambda k: (k != "protocol", k)):
            if res.get(k) != first.get(k):
                raise GpdInputError(f"{name}: {k} differs from {names[0]}'s ({res.get(k)!r} against {first.get(k)!r})")
        for key in ("model", "fit_model"):
            model = [None if r.get(key) is None else os.path.basename(r[key]) for r in (res, first)]
            if model[0] != model[1]:
                raise GpdInputError(f"{name}: {key} differs from {names[0]}'s ({model[0]} against {model[1]})")
        for p in res["per_seed"]:
            for r in p["rounds"]:
                if not isinstance(r.get("index"), int):
                    raise GpdInputError(f"{name}: a round of seed {p['seed']} has no index")
                key = (int(p["seed"]), int(r["index"]))
                if key in owner:
                    raise GpdInputError(f"{name}: round {key[1]} of seed {key[0]} is also in {owner[key]}")
                owner[key] = name
                rounds.setdefault(key[0], []).append(r)
    seeds = sorted(rounds)
    held = {s: sorted(int(r["index"]) for r in rounds[s]) for s in seeds}
    lo = held[seeds[0]][0]
    span = list(range(lo, lo + len(held[seeds[0]])))

    def listed(s):
        return f"seed {s} has rounds {held[s][0]}-{held[s][-1]} ({len(held[s])})"

    for s in seeds:
        if held[s] != span:
            raise GpdInputError(f"merged runs: every seed needs the same unbroken rounds, but {listed(seeds[0])} "
                                f"and {listed(s)}" + ("" if held[s] == list(range(held[s][0], held[s][-1] + 1)) else ", with gaps"))
    per_seed = []
    for s in seeds:
        logs = sorted(rounds[s], key=lambda r: int(r["index"]))
        per_seed.append({"seed": s, "summary": summarise(logs), "rounds": logs})
    out = {k: v for k, v in first.items() if k not in ("per_seed", "overall", "seeds")}
    out.update(seeds=seeds, first_round=lo, rounds_per_seed=len(span), per_seed=per_seed,
               overall=overall_summary(per_seed), merged_from=list(names))
    return out


def _round_counts(r: dict) -> tuple[int, int, int, int]:
    """(attempts, successes, removed, objects) of one round log, as :func:`gpd.sim.clutter.summarise` counts them."""
    from ..sim.clutter import summarise

    s = summarise([r])
    return s["attempts"], s["successes"], s["removed"], s["objects"]


def _round_play(r: dict) -> list:
    """What a round did, to tell whether two runs played it alike: each planned attempt's pose
    (to 0.1 mm and 1e-4) and outcome, and the round's ending."""
    return [[[round(float(v), 4) for row in a["T_world_hand"] for v in row], bool(a["success"])]
            for a in r["attempts"] if a.get("planned", True)] + [r["end"]]


def compare_results(base: dict, other: dict, names: tuple[str, str] = ("base", "other"), resamples: int = 10_000,
                    rng: np.random.Generator | None = None) -> dict:
    """Two runs of ``gpd bench clutter`` on the same seeds and rounds (results dicts, e.g.
    :func:`read_results`, from the files ``names``), compared round by round: each run's pooled
    success rate (successes / attempts) and cleared rate (removed / objects); how many rounds
    the two played differently (:func:`_round_play`) and, in those, each run's attempts,
    successes and removed objects; and a paired bootstrap over the rounds (``resamples``
    draws of the rounds with replacement, the same draw for both runs, from ``rng``, default
    ``default_rng(0)``) of the difference other - base in either rate, with its 2.5 and 97.5
    percentiles (``gsr_diff_ci``, ``dr_diff_ci``, fractions) and the share of draws in which
    ``other`` was not better (``p_gsr_not_better``). GpdInputError naming the file when
    the two do not hold the same (seed, round) pairs."""
    from ..errors import GpdInputError

    if isinstance(resamples, bool) or not isinstance(resamples, int) or resamples < 1:
        raise ValueError(f"compare_results: resamples must be a positive integer, got {resamples!r}")
    rng = np.random.default_rng(0) if rng is None else rng
    runs = []
    for res, name in zip((base, other), names):
        rounds = {}
        for p in res["per_seed"]:
            for r in p["rounds"]:
                rounds[int(p["seed"]), int(r["index"])] = r
        runs.append(rounds)
    if set(runs[0]) != set(runs[1]):
        only = sorted(set(runs[0]) ^ set(runs[1]))[:3]
        raise GpdInputError(f"{names[1]}: holds other rounds than {names[0]} (seed, round) {only}...; "
                            "compare runs of the same seeds and rounds")
    keys = sorted(runs[0])
    if not keys:
        raise GpdInputError(f"{names[0]}, {names[1]}: no rounds to compare")
    counts = np.array([[_round_counts(run[k]) for k in keys] for run in runs], dtype=np.int64)  # (2, R, 4)
    changed = np.array([_round_play(runs[0][k]) != _round_play(runs[1][k]) for k in keys])

    def rates(t):  # totals (..., 4) -> (gsr, dr) (...,)
        with np.errstate(invalid="ignore", divide="ignore"):
            return t[..., 1] / t[..., 0], t[..., 2] / t[..., 3]

    gsr, dr = rates(counts.sum(axis=1))
    n = len(keys)
    times = rng.multinomial(n, np.full(n, 1.0 / n), size=resamples)  # (resamples, R): how often each round is drawn
    boot_gsr, boot_dr = rates(np.einsum("br,krc->kbc", times, counts))  # (2, resamples) each
    d_gsr, d_dr = boot_gsr[1] - boot_gsr[0], boot_dr[1] - boot_dr[0]

    def ci(d):
        d = d[np.isfinite(d)]
        return [float(np.percentile(d, 2.5)), float(np.percentile(d, 97.5))] if len(d) else [None, None]

    def totals(c):
        t = c.sum(axis=0)
        return {"attempts": int(t[0]), "successes": int(t[1]), "removed": int(t[2]), "objects": int(t[3])}

    return {"base": names[0], "other": names[1], "rounds": len(keys), "rounds_changed": int(changed.sum()),
            "gsr": [float(gsr[0]), float(gsr[1])], "dr": [float(dr[0]), float(dr[1])],
            "gsr_diff": float(gsr[1] - gsr[0]), "dr_diff": float(dr[1] - dr[0]),
            "gsr_diff_ci": ci(d_gsr), "dr_diff_ci": ci(d_dr),
            "p_gsr_not_better": float(np.mean(d_gsr[np.isfinite(d_gsr)] <= 0)) if np.isfinite(d_gsr).any() else None,
            "in_changed_rounds": [totals(counts[0][changed]), totals(counts[1][changed])],
            "resamples": resamples}


def format_comparison(c: dict) -> str:
    """:func:`compare_results` as a few lines of text (percentages)."""
    def pct(v):
        return "-" if v is None or not np.isfinite(v) else f"{100 * v:.1f}"

    a, b = c["in_changed_rounds"]
    return "\n".join([
        f"{c['rounds']} rounds, {c['rounds_changed']} played differently",
        f"GSR (pooled): {c['base']} {pct(c['gsr'][0])}, {c['other']} {pct(c['gsr'][1])}; difference {pct(c['gsr_diff'])} points, "
        f"95% paired bootstrap interval {pct(c['gsr_diff_ci'][0])} to {pct(c['gsr_diff_ci'][1])}",
        f"DR (pooled): {c['base']} {pct(c['dr'][0])}, {c['other']} {pct(c['dr'][1])}; difference {pct(c['dr_diff'])} points, "
        f"interval {pct(c['dr_diff_ci'][0])} to {pct(c['dr_diff_ci'][1])}",
        f"in the rounds played differently: {c['base']} lifted {a['successes']} of {a['attempts']} ({a['removed']} of "
        f"{a['objects']} removed), {c['other']} {b['successes']} of {b['attempts']} ({b['removed']} of {b['objects']})"])


#: What a journal's first line says it is (:class:`RoundJournal`).
JOURNAL_KIND = "gpd bench clutter rounds"


def journal_path(results_path: str) -> str:
    """Where ``gpd bench clutter --json RESULTS`` keeps the rounds it has finished while it runs."""
    return results_path + ".rounds.jsonl"


class RoundJournal:
    """The rounds a benchmark has finished, one JSON line each after a header line that holds
    the benchmark's settings, appended as each round ends, so that a run that is killed (or
    loses its machine) resumes where it stopped: a round is replayed from its seed and index
    alone (:func:`gpd.sim.clutter.round_rng`), so a resumed run's rounds are those of an
    unbroken one.

    ``open()`` reads the rounds already there when the header's settings equal ``settings``
    (GpdInputError naming the file and the first setting that differs otherwise), drops a last
    line a kill cut short, and writes the header to a new file. ``append(log)`` adds a round;
    ``remove()`` deletes the file once the results are written."""

    def __init__(self, path: str, settings: dict):
        import json

        self.path = path
        self.settings = json.loads(json.dumps(settings))  # as a file holds them: lists, not tuples
        self._fh = None

    def open(self) -> dict:
        """The finished rounds, ``{(seed, index): round log}``, and the journal open for appending."""
        import json
        import os

        from ..errors import GpdInputError

        rounds, good = {}, 0
        if os.path.exists(self.path):
            with open(self.path, "rb") as fh:
                lines = fh.read().split(b"\n")
            for n, line in enumerate(lines[:-1]):  # each whole line ends in a newline; the rest was cut short
                try:
                    entry = json.loads(line)
                except (json.JSONDecodeError, UnicodeDecodeError):
                    raise GpdInputError(f"{self.path}: line {n + 1} is not JSON; not a journal of gpd bench clutter "
                                        "(delete it to start over)") from None
                if n == 0:
                    self._check(entry)
                elif not isinstance(entry, dict) or not isinstance(entry.get("seed"), int) or not isinstance(entry.get("index"), int):
                    raise GpdInputError(f"{self.path}: line {n + 1} is not a round (no seed and index)")
                else:
                    rounds[entry["seed"], entry["index"]] = entry
                good += len(line) + 1
        if good == 0:
            with open(self.path, "w") as fh:
                fh.write(json.dumps({"journal": JOURNAL_KIND, "settings": self.settings}) + "\n")
        else:
            with open(self.path, "r+b") as fh:
                fh.truncate(good)
        self._fh = open(self.path, "a")
        return rounds

    def _check(self, header) -> None:
        from ..errors import GpdInputError

        if not isinstance(header, dict) or header.get("journal") != JOURNAL_KIND or not isinstance(header.get("settings"), dict):
            raise GpdInputError(f"{self.path}: not a journal of gpd bench clutter (delete it to start over)")
        stored = header["settings"]
        for k in sorted(set(stored) | set(self.settings)):
            if stored.get(k) != self.settings.get(k):
                raise GpdInputError(f"{self.path}: holds rounds of another benchmark ({k}: {stored.get(k)!r} there, "
                                    f"{self.settings.get(k)!r} now); delete it to start over, or write --json elsewhere")

    def append(self, log: dict) -> None:
        import json

        self._fh.write(json.dumps(log) + "\n")
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def remove(self) -> None:
        import os

        self.close()
        if os.path.exists(self.path):
            os.unlink(self.path)


__all__ = ["ADDED_KEYS", "CONTINGENCIES", "JOURNAL_KIND", "RoundJournal", "compare_results", "format_comparison", "journal_path",
           "merge_results", "object_pool", "pool_width", "read_results", "RUN_KEYS"]
