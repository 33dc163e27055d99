"""``gpd dataset build``: training sets from mesh collections (paper section IV.C).

For each mesh: render ``views_per_object`` partial views with a realistic depth sensor
(:mod:`gpd.dataset.render`), search candidates in each view, label every candidate on the whole
mesh (:mod:`gpd.dataset.labels`), keep at most ``max_per_class`` of each label per view, and
encode their images from the view, as detection would see them. Each object's exemplars go to one
HDF5 shard (:mod:`gpd.dataset.shards`); ``manifest.json`` (:mod:`gpd.dataset.manifest`) records
the configuration, seed, code version, each mesh's path and sha256, counts and the split.

Safe and resumable: every object draws its random numbers from its own generator, seeded by the
build seed and the mesh's sha256, so the result does not depend on the order, the number of
workers or the backend; a shard is written under a temporary name and renamed when complete, and
a rerun skips the objects whose shard is complete, so killing a build loses only the objects in
flight. Workers (local processes or Ray tasks) return the arrays; only the driver writes files.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
import subprocess
import time
from dataclasses import dataclass

import numpy as np

from ..config import Config, ImageConfig, PreprocessConfig, SearchConfig
from ..errors import GpdInputError
from ..io.atomic import write_atomic
from .manifest import FORMAT, VERSION, manifest_path, read_manifest
from .merge import add_merge_parser
from .shards import Shard, finished_shard, read_shard, shard_checksum, shard_path, write_shard

log = logging.getLogger(__name__)

#: The scene modes of ``gpd dataset build --scene``.
SCENES = ("isolated", "table", "pile")
#: The BuildConfig fields of the scene modes with the values of a build made before they existed
#: (an isolated build): a manifest without them is read as holding these.
SCENE_DEFAULTS = {"scene": "isolated", "objects_per_scene": 1, "scene_margin": 0.04, "tilt_deg": [30.0, 60.0]}


@dataclass(frozen=True)
class BuildConfig:
    """How a dataset is built.

    views_per_object: rendered views per mesh.
    samples_per_view: candidate-search samples per view.
    max_per_class: exemplars kept per label per view (balancing).
    scale: multiplies mesh coordinates (for meshes not in metres, e.g. 0.001 for millimetres).
    distance: (min, max) camera distance from the object's centre, metres.
    val_view_fraction: the last ceil(fraction * views) view indices are the held-out views.
    val_object_fraction: objects held out whole, chosen from the seed and their sha256.
    scene: what each view shows (see :mod:`gpd.dataset.scenes`): "isolated" (the mesh alone,
        cameras all around it), "table" (the mesh resting on a table, settled with pybullet) or
        "pile" (the mesh dropped onto the table with ``objects_per_scene - 1`` other meshes of the
        build's list); the camera is then ``distance`` from the object's centre and ``tilt_deg``
        (min, max) degrees from looking straight down.
    objects_per_scene: objects per scene: 1 for "isolated" and "table", at least 2 for "pile".
    scene_margin: table and pile views: candidates are searched in the points whose x and y lie
        within this many metres of the object's bounding box (the table and the neighbours
        around it included), metres.
    tilt_deg: table and pile views: (min, max) angle of the optical axis from straight down, degrees.
    """

    views_per_object: int = 20
    samples_per_view: int = 200
    max_per_class: int = 250
    scale: float = 1.0
    distance: tuple[float, float] = (0.5, 0.7)
    val_view_fraction: float = 0.15
    val_object_fraction: float = 0.15
    scene: str = "isolated"
    objects_per_scene: int = 1
    scene_margin: float = 0.04
    tilt_deg: tuple[float, float] = (30.0, 60.0)

    def __post_init__(self):
        for name in ("views_per_object", "samples_per_view", "max_per_class"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise GpdInputError(f"--{name.replace('_', '-')}: must be an integer >= 1, got {v!r}")
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise GpdInputError(f"--scale: must be a positive number, got {self.scale}")
        d = tuple(float(x) for x in self.distance)
        if len(d) != 2 or not 0 < d[0] <= d[1]:
            raise GpdInputError(f"distance: needs 0 < min <= max metres, got {list(self.distance)}")
        object.__setattr__(self, "distance", d)
        for name in ("val_view_fraction", "val_object_fraction"):
            if not 0 <= getattr(self, name) < 1:
                raise GpdInputError(f"{name}: must lie in [0, 1)")
        if self.scene not in SCENES:
            raise GpdInputError(f"--scene: must be one of {', '.join(SCENES)}, got {self.scene!r}")
        k = self.objects_per_scene
        if not (isinstance(k, int) and k >= 1):
            raise GpdInputError(f"--objects-per-scene: must be an integer >= 1, got {k!r}")
        if self.scene == "pile" and k < 2:
            raise GpdInputError(f"--objects-per-scene: a pile needs at least 2 objects, got {k}")
        if self.scene != "pile" and k != 1:
            raise GpdInputError(f"--objects-per-scene {k}: only with --scene pile ({self.scene} scenes hold one object)")
        if not (math.isfinite(self.scene_margin) and self.scene_margin > 0):
            raise GpdInputError(f"--scene-margin: must be a positive number of metres, got {self.scene_margin}")
        t = tuple(float(x) for x in self.tilt_deg)
        if len(t) != 2 or not 0 <= t[0] <= t[1] <= 90:
            raise GpdInputError(f"tilt_deg: needs 0 <= min <= max <= 90 degrees, got {list(self.tilt_deg)}")
        object.__setattr__(self, "tilt_deg", t)


def detection_config(channels: int = 15, samples: int = 200) -> Config:
    """The pipeline settings a training view is processed with: no workspace crop (the view holds
    one object), the default voxel grid, normals and hand; ``channels``-channel images."""
    return Config(preprocess=PreprocessConfig(workspace=None), search=SearchConfig(num_samples=samples),
                  image=ImageConfig(channels=channels))


def object_seed(seed: int, mesh_sha256: str) -> np.random.SeedSequence:
    """The seed sequence of one object: a function of the build seed and the mesh bytes only."""
    return np.random.SeedSequence([int(seed), int(mesh_sha256[:16], 16)])


def val_views(build: BuildConfig) -> list[int]:
    k = math.ceil(build.val_view_fraction * build.views_per_object) if build.val_view_fraction else 0
    return list(range(build.views_per_object - k, build.views_per_object))


def is_val_object(seed: int, mesh_sha256: str, fraction: float) -> bool:
    h = hashlib.sha256(f"{seed}:{mesh_sha256}".encode()).digest()
    return int.from_bytes(h[:8], "big") / 2.0 ** 64 < fraction


@dataclass(frozen=True)
class ObjectResult:
    """What a worker returns for one mesh: the shard, or why it was skipped."""

    path: str
    name: str
    sha256: str
    shard: Shard | None
    reason: str = ""
    warnings: tuple = ()
    seconds: float = 0.0


def build_object(path: str, build: BuildConfig, config: Config, seed: int, pool: tuple = ()) -> ObjectResult:
    """All the exemplars of one mesh (runs in a worker).

    pool: every mesh path of the build, in list order (a pile's neighbours are drawn from it,
    excluding ``path``); unused by isolated and table scenes.
    """
    from .exemplars import exemplars_from_view
    from .meshes import MeshSkipped, load_mesh
    from .render import render_view, views_around

    t0 = time.perf_counter()
    name = os.path.splitext(os.path.basename(path))[0]
    try:
        loaded = load_mesh(path, scale=build.scale)
    except MeshSkipped as e:
        sha = shard_checksum(path) if os.path.isfile(path) else ""
        return ObjectResult(path, name, sha, None, reason=str(e), seconds=time.perf_counter() - t0)
    rng = np.random.default_rng(object_seed(seed, loaded.sha256))
    if build.scene != "isolated":
        from .scenes import scene_object_result

        return scene_object_result(path, loaded, build, config, rng, pool, t0)
    poses = views_around(np.zeros(3), rng, build.views_per_object, distance=build.distance)
    parts = new_parts()
    points = []
    for v, T_world_camera in enumerate(poses):
        view = render_view([loaded.mesh], T_world_camera, rng)
        points.append(len(view.cloud))
        if len(view.cloud) < 10:
            continue
        ex = exemplars_from_view(view.cloud, [loaded.mesh], config, rng, build.max_per_class)
        if len(ex.labels) == 0:
            continue
        add_exemplars(parts, ex, v)
    shard = assemble_shard(path, loaded, config, parts, poses, points)
    return ObjectResult(path, loaded.name, loaded.sha256, shard, warnings=tuple(loaded.warnings),
                        seconds=time.perf_counter() - t0)


def new_parts() -> dict:
    """Empty per-view lists of a shard's arrays, filled by :func:`add_exemplars`."""
    return {k: [] for k in ("images", "labels", "T", "width", "view")}


def add_exemplars(parts: dict, ex, view: int, T_object_cloud: np.ndarray | None = None) -> None:
    """Append one view's exemplars ``ex`` (:func:`gpd.dataset.exemplars.exemplars_from_view`) to
    ``parts``; the hand poses are moved into the object's frame by ``T_object_cloud`` (4, 4)
    when given (views rendered in a scene frame)."""
    parts["images"].append(ex.images)
    parts["labels"].append(ex.labels)
    T = ex.grasps.T_cloud_hand
    parts["T"].append(T if T_object_cloud is None else np.asarray(T_object_cloud)[None] @ T)
    parts["width"].append(ex.grasps.width)
    parts["view"].append(np.full(len(ex.labels), view, dtype=np.int16))


def assemble_shard(path: str, loaded, config: Config, parts: dict, views_T, points, extra_attrs: dict | None = None) -> Shard:
    """The object's :class:`Shard` from its ``parts`` (empty arrays of the right shapes when no
    view gave an exemplar), the views' poses (V, 4, 4) and point counts (V,), and its attributes
    (``extra_attrs`` after the common ones)."""
    c, s = config.image.channels, config.image.size
    cat = {k: (np.concatenate(v) if v else None) for k, v in parts.items()}
    attrs = {"mesh_path": os.path.abspath(path), "mesh_sha256": loaded.sha256, "channels": c,
             "image": dataclasses.asdict(config.image), "watertight": int(loaded.watertight)}
    attrs.update(extra_attrs or {})
    return Shard(
        object=loaded.name,
        images=cat["images"] if cat["images"] is not None else np.zeros((0, c, s, s), np.uint8),
        labels=cat["labels"] if cat["labels"] is not None else np.zeros(0, np.int8),
        T_cloud_hand=cat["T"] if cat["T"] is not None else np.zeros((0, 4, 4)),
        width=cat["width"] if cat["width"] is not None else np.zeros(0),
        view=cat["view"] if cat["view"] is not None else np.zeros(0, np.int16),
        views_T=np.asarray(views_T).reshape(-1, 4, 4), views_points=np.asarray(points, dtype=np.int32),
        attrs=attrs)


def code_version() -> str:
    """The package version, plus the git commit (and "+dirty") when run from a checkout."""
    from .. import __version__

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    try:
        commit = subprocess.run(["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", root, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "", ""
    return f"{__version__}+{commit}{'.dirty' if dirty else ''}" if commit else __version__


def _settings(build: BuildConfig, config: Config, seed: int) -> dict:
    return {"seed": int(seed), "build": dataclasses.asdict(build), "config": config.to_dict()}


def _stored_settings(manifest: dict) -> dict:
    """The settings a manifest was built with, the scene fields filled in with
    :data:`SCENE_DEFAULTS` when it predates them (an isolated build)."""
    out = {k: manifest.get(k) for k in ("seed", "build", "config")}
    if isinstance(out["build"], dict):
        out["build"] = {**SCENE_DEFAULTS, **out["build"]}
    return out


def _entry(out: str, res: ObjectResult, seed: int, build: BuildConfig) -> dict:
    e = {"object": res.name, "mesh_path": os.path.abspath(res.path), "mesh_sha256": res.sha256}
    if res.shard is None:
        return {**e, "status": "skipped", "reason": res.reason}
    path = shard_path(out, res.name)
    labels = res.shard.labels
    return {**e, "status": "done", "reason": "", "warnings": list(res.warnings),
            "shard": os.path.relpath(path, out), "shard_sha256": shard_checksum(path),
            "counts": {"negative": int(np.sum(labels == 0)), "positive": int(np.sum(labels == 1))},
            "views": int(len(res.shard.views_points)), "seconds": round(res.seconds, 3),
            "val_object": is_val_object(seed, res.sha256, build.val_object_fraction)}


def write_manifest(out: str, build: BuildConfig, config: Config, seed: int, entries: list[dict],
                   versions: list[str] | None = None) -> dict:
    """Write ``manifest.json`` (atomically) for the objects in ``entries``; returns it.
    ``versions``: the code versions that built it, oldest first (a resumed build adds one)."""
    versions = versions or [code_version()]
    from ..encoding.layout import channel_names

    done = [e for e in entries if e["status"] == "done"]
    neg = sum(e["counts"]["negative"] for e in done)
    pos = sum(e["counts"]["positive"] for e in done)
    manifest = {
        "format": FORMAT, "version": VERSION, "code_version": versions[-1], "code_versions": list(versions),
        **_settings(build, config, seed),
        "channels": config.image.channels, "channel_names": list(channel_names(config.image.channels)),
        "scene": {"mode": build.scene, "objects_per_scene": build.objects_per_scene},
        "objects": sorted(entries, key=lambda e: e["object"]),
        "split": {"val_objects": sorted(e["object"] for e in done if e.get("val_object")),
                  "val_views": val_views(build)},
        "counts": {"objects": len(done), "skipped": len(entries) - len(done), "exemplars": neg + pos,
                   "negative": neg, "positive": pos},
    }
    write_atomic(manifest_path(out), lambda f: json.dump(manifest, f, indent=1), binary=False)
    return manifest


def _finished(out: str, path: str, name: str, sha: str) -> Shard | None:
    """The complete shard already built for this mesh, or None."""
    shard = finished_shard(shard_path(out, name))
    return shard if shard is not None and shard.attrs.get("mesh_sha256") == sha else None


def build_dataset(meshes: list[str], out: str, build: BuildConfig = BuildConfig(), channels: int = 15,
                  seed: int = 0, workers: int = 1, backend: str = "local", address: str | None = None,
                  progress: bool = True) -> dict:
    """Build (or finish building) the dataset of ``meshes`` in directory ``out``; returns the
    manifest. A rerun with the same settings skips the objects already done. In pile scenes the
    neighbours are drawn from ``meshes`` (in this order), so a resumed pile build needs the same
    list."""
    config = detection_config(channels, build.samples_per_view)
    os.makedirs(os.path.join(out, "shards"), exist_ok=True)
    for stale in os.listdir(os.path.join(out, "shards")):  # shards a killed build left half-written
        if stale.startswith(".") and stale.endswith(".tmp"):
            os.unlink(os.path.join(out, "shards", stale))
    versions = [code_version()]  # taken once, when the build starts
    if os.path.isfile(manifest_path(out)):
        old = read_manifest(out)
        if _stored_settings(old) != json.loads(json.dumps(_settings(build, config, seed))):
            raise GpdInputError(f"{out}: holds a dataset built with other settings or seed; use a new directory")
        previous = old.get("code_versions") or [old.get("code_version", "unknown")]
        versions = previous + [v for v in versions if v != previous[-1]]
    names = [os.path.splitext(os.path.basename(p))[0] for p in meshes]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise GpdInputError(f"mesh names must be unique (one shard each): {dup[:5]}")
    entries, todo = [], []
    for path in meshes:
        name = os.path.splitext(os.path.basename(path))[0]
        sha = shard_checksum(path)
        shard = _finished(out, path, name, sha)
        if shard is not None:
            entries.append(_entry(out, ObjectResult(path, name, sha, shard), seed, build))
        else:
            todo.append(path)
    if entries:
        log.info("%d of %d objects already built in %s", len(entries), len(meshes), out)
    write_manifest(out, build, config, seed, entries, versions)
    runner = _run_ray if backend == "ray" else _run_local
    bar = _Progress(len(meshes), len(entries), enabled=progress)
    pool = tuple(meshes) if build.scene == "pile" else ()
    results = runner(todo, build, config, seed, workers, address, pool)
    try:
        for res in results:
            if res.shard is not None:
                write_shard(shard_path(out, res.name), res.shard)
            for w in res.warnings:
                log.warning("%s: %s", res.path, w)
            if res.shard is None:
                log.warning("%s: skipped (%s)", res.path, res.reason)
            entries.append(_entry(out, res, seed, build))
            write_manifest(out, build, config, seed, entries, versions)
            bar.update(0 if res.shard is None else len(res.shard))
    finally:
        results.close()  # an error here stops the workers now, not when the generator is collected
        bar.close()
    return write_manifest(out, build, config, seed, entries, versions)


def _task(args):
    return build_object(*args)


def _run_local(todo, build, config, seed, workers, address, pool=()):
    if workers <= 1:
        for path in todo:
            yield build_object(path, build, config, seed, pool)
        return
    from concurrent.futures import as_completed

    from ..parallel import process_pool

    with process_pool(workers, initializer=_worker_init) as executor:
        futures = [executor.submit(_task, (p, build, config, seed, pool)) for p in todo]
        for fut in as_completed(futures):
            yield fut.result()


def _worker_init():
    """One thread per worker process: the workers are the parallelism."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _run_ray(todo, build, config, seed, workers, address, pool=()):
    try:
        import ray
    except ImportError:
        raise GpdInputError("--backend ray: Ray is not installed (pip install 'gpd[ray]')") from None
    started = not ray.is_initialized()
    if started:
        kwargs = {"address": address} if address else {"num_cpus": max(1, workers)}
        ray.init(include_dashboard=False, log_to_driver=False, logging_level="WARNING", **kwargs)
    try:
        remote = ray.remote(num_cpus=1)(build_object)
        pending = [remote.remote(p, build, config, seed, pool) for p in todo]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
    finally:
        if started:
            ray.shutdown()


class _Progress:
    """A rich progress bar (objects, exemplars per second) on stderr, or nothing."""

    def __init__(self, total: int, done: int, enabled: bool = True):
        self._bar = None
        self._exemplars = 0
        self._t0 = time.perf_counter()
        if enabled and total:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
            from rich.console import Console

            self._bar = Progress(TextColumn("objects"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                                 TextColumn("{task.fields[rate]}"), console=Console(stderr=True))
            self._task = self._bar.add_task("build", total=total, completed=done, rate="")
            self._bar.start()

    def update(self, exemplars: int):
        self._exemplars += exemplars
        if self._bar is not None:
            rate = self._exemplars / max(time.perf_counter() - self._t0, 1e-9)
            self._bar.update(self._task, advance=1, rate=f"{self._exemplars} exemplars, {rate:.0f}/s")

    def close(self):
        if self._bar is not None:
            self._bar.stop()


def verify_dataset(out: str) -> list[str]:
    """Problems found in a dataset (empty when it is sound): every done object's shard exists,
    has the recorded sha256, reads back and holds the recorded counts."""
    manifest = read_manifest(out)
    problems = []
    for e in manifest.get("objects", []):
        if e.get("status") != "done":
            continue
        path = os.path.join(out, e["shard"])
        if not os.path.isfile(path):
            problems.append(f"{path}: missing")
            continue
        if shard_checksum(path) != e["shard_sha256"]:
            problems.append(f"{path}: checksum differs from the manifest (truncated or altered)")
            continue
        try:
            shard = read_shard(path)
        except GpdInputError as err:
            problems.append(str(err))
            continue
        counts = {"negative": int(np.sum(shard.labels == 0)), "positive": int(np.sum(shard.labels == 1))}
        if counts != e["counts"] or len(shard.images) != len(shard.labels):
            problems.append(f"{path}: holds {counts}, the manifest says {e['counts']}")
    total = sum(e["counts"]["negative"] + e["counts"]["positive"] for e in manifest["objects"] if e.get("status") == "done")
    if total != manifest["counts"]["exemplars"]:
        problems.append(f"{manifest_path(out)}: exemplar total {manifest['counts']['exemplars']} != sum over objects {total}")
    return problems


# ---- command line -------------------------------------------------------------------------

def add_dataset_parser(sub) -> None:
    p = sub.add_parser("dataset", help="build and check training sets from meshes")
    dsub = p.add_subparsers(dest="dataset_command", required=True)
    b = dsub.add_parser("build", help="render views of meshes, label candidates on the meshes, write HDF5 shards")
    b.add_argument("meshes", metavar="MESHES", help="a folder of meshes (obj stl ply off) or a text file listing them")
    b.add_argument("out", metavar="OUT", help="dataset directory (created; a rerun resumes)")
    b.add_argument("--views-per-object", type=int, default=BuildConfig.views_per_object)
    b.add_argument("--samples-per-view", type=int, default=BuildConfig.samples_per_view)
    b.add_argument("--channels", type=int, default=15, choices=(15, 12, 3, 1))
    b.add_argument("--max-per-class", type=int, default=BuildConfig.max_per_class)
    b.add_argument("--scale", type=float, default=1.0, help="multiply mesh coordinates (e.g. 0.001 for mm)")
    b.add_argument("--workers", type=int, default=1)
    b.add_argument("--backend", choices=("local", "ray"), default="local")
    b.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--scene", choices=SCENES, default="isolated",
                   help="isolated: the mesh alone, views all around (default); table: resting on a table "
                        "(pybullet), views from above; pile: dropped with other meshes of the list onto the table")
    b.add_argument("--objects-per-scene", type=int,
                   help="objects in a pile, the mesh itself included (default 4; only with --scene pile)")
    b.add_argument("--scene-margin", type=float, default=BuildConfig.scene_margin,
                   help="table and pile views: search candidates up to this many metres around the object "
                        f"in x and y (default {BuildConfig.scene_margin})")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.set_defaults(func=cmd_dataset_build)
    add_sim_parser(dsub)
    add_merge_parser(dsub)
    v = dsub.add_parser("verify", help="check a dataset's shards against its manifest")
    v.add_argument("out", metavar="OUT")
    v.set_defaults(func=cmd_dataset_verify)


def cmd_dataset_build(args) -> int:
    from .meshes import mesh_list

    if args.workers < 1:
        raise GpdInputError(f"--workers: must be >= 1, got {args.workers}")
    k = args.objects_per_scene if args.objects_per_scene is not None else (4 if args.scene == "pile" else 1)
    if args.scene == "isolated" and args.scene_margin != BuildConfig.scene_margin:
        raise GpdInputError("--scene-margin: only with --scene table or pile")
    build = BuildConfig(views_per_object=args.views_per_object, samples_per_view=args.samples_per_view,
                        max_per_class=args.max_per_class, scale=args.scale, scene=args.scene,
                        objects_per_scene=k, scene_margin=args.scene_margin)
    meshes = mesh_list(args.meshes)
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise GpdInputError(f"{args.out}: exists and is not a directory")
    t = time.perf_counter()
    manifest = build_dataset(meshes, args.out, build, args.channels, args.seed, args.workers, args.backend,
                             args.address, progress=not args.no_progress)
    c = manifest["counts"]
    dt = time.perf_counter() - t
    print(f"{c['objects']} objects ({c['skipped']} skipped), {c['exemplars']} exemplars "
          f"({c['positive']} positive, {c['negative']} negative) in {args.out}; {dt:.1f} s")
    return 0


def add_sim_parser(dsub) -> None:
    """``gpd dataset sim``: labels by execution in the simulator (:mod:`gpd.sim.labels`; it
    imports neither pybullet nor torch until it labels)."""
    from ..sim.labels import ADVANCES, LABELS, SHAPES, SimLabelConfig

    d = {f.name: f.default for f in dataclasses.fields(SimLabelConfig)}
    s = dsub.add_parser("sim", help="label the clutter planner's hands by executing them in pybullet (Panda hand); "
                                    "writes a dataset for gpd train --init ... --split object")
    s.add_argument("meshes", metavar="MESHES", help="a folder of meshes or a text file listing them (train objects)")
    s.add_argument("out", metavar="OUT", help="dataset directory (created; a rerun resumes)")
    s.add_argument("--scenes", type=int, default=100, help="scenes to label (default 100)")
    s.add_argument("--scene", choices=("pile", "packed", "mixed"), default=d["scene"],
                   help="VGN scene kind; mixed alternates pile and packed (default)")
    s.add_argument("--objects-per-scene", type=int, default=d["objects"],
                   help=f"objects drawn per scene (default {d['objects']}, the VGN protocol's)")
    s.add_argument("--states", type=int, default=d["states"], help=f"states per scene, one object removed between "
                                                                   f"two (default {d['states']})")
    s.add_argument("--random", type=int, default=d["random"], help=f"hands drawn uniformly per state (default {d['random']})")
    s.add_argument("--top", type=int, default=d["top"], help=f"further hands per state by utility (default {d['top']})")
    s.add_argument("--planner-hands", type=int, default=d["planner"],
                   help=f"further hands per state, the planner's own grasps in its order (default {d['planner']})")
    s.add_argument("--advance", choices=ADVANCES, default=d["advance"],
                   help="how the next state is reached: success, a succeeded hand is executed again (or a random "
                        "object taken away); planner, the planner's first grasp is executed as the benchmark does, "
                        f"so states after failures are labelled too (default {d['advance']})")
    s.add_argument("--hard-only", action="store_true",
                   help="label only the states where the planner's first pass (a first-tier hand scoring "
                        "PREFER_SCORE or more) is empty on one search; needs --advance planner")
    s.add_argument("--object-scale", type=float, nargs=2, metavar=("LOW", "HIGH"),
                   help="scale range of the objects (default the VGN protocol's)")
    s.add_argument("--shapes", choices=SHAPES, default=d["shapes"],
                   help="the objects' collision shapes: pybullet, pybullet's V-HACD defaults (the shipped sim "
                        "model's labels); fine, the clutter benchmark's finer V-HACD pieces "
                        f"(default {d['shapes']})")
    s.add_argument("--label", choices=LABELS, default=d["label"],
                   help="what a label says: execution, whether the Panda lifted an object; fit, whether the hand's "
                        "target stays clear of the open pads (the simulator's ground truth of the width; nothing "
                        f"is executed; for gpd bench clutter --fit-model) (default {d['label']})")
    s.add_argument("--model", help="LeNet checkpoint that scores the hands (default the clutter planner's, "
                                   "models/gpd_lenet_15_sim.pt)")
    s.add_argument("--workers", type=int, default=1)
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(func=cmd_dataset_sim)


def cmd_dataset_sim(args) -> int:
    from ..sim.labels import SimLabelConfig, build_sim_dataset
    from .meshes import mesh_list

    scale = None if args.object_scale is None else tuple(args.object_scale)
    config = SimLabelConfig(scene=args.scene, objects=args.objects_per_scene, states=args.states,
                            random=args.random, top=args.top, object_scale=scale, planner=args.planner_hands,
                            advance=args.advance, hard_only=args.hard_only, shapes=args.shapes,
                            label=args.label)
    if args.model is not None and not os.path.isfile(args.model):
        raise GpdInputError(f"{args.model}: no such model file")
    t = time.perf_counter()
    manifest = build_sim_dataset(mesh_list(args.meshes), args.out, args.scenes, config, args.seed, args.model,
                                 args.workers, log=lambda line: print(line, flush=True))
    c = manifest["counts"]
    print(f"{c['objects']} scenes, {c['exemplars']} exemplars ({c['positive']} positive, {c['negative']} negative) "
          f"in {args.out}; {time.perf_counter() - t:.1f} s")
    return 0


def cmd_dataset_verify(args) -> int:
    problems = verify_dataset(args.out)
    manifest = read_manifest(args.out)
    for p in problems:
        print(p)
    c = manifest["counts"]
    print(f"{args.out}: {c['objects']} objects, {c['exemplars']} exemplars: "
          + ("OK" if not problems else f"{len(problems)} problem(s)"))
    return 0 if not problems else 1
