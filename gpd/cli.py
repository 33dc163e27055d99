"""The ``gpd`` command. Thin: parses arguments, calls the API, prints a short summary.

Bad input (unreadable file, invalid option) prints one line ``gpd: error: ...`` and exits with
status 2, writing no output file.
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import os
import signal
import sys
import time

import numpy as np

from .errors import GpdInputError
from .io.atomic import check_output as _check_output_path
from .parallel import Terminated, sigterm_interrupts
from .shipped import shipped_model_path


def _add_cloud_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="YAML config (see `gpd config`)")
    p.add_argument("--camera", nargs=3, type=float, action="append", metavar=("X", "Y", "Z"),
                   help="camera position in metres; once per cloud file (default: the file's own, else the origin)")
    p.add_argument("--workspace", nargs=6, type=float, metavar=("XMIN", "XMAX", "YMIN", "YMAX", "ZMIN", "ZMAX"),
                   help="crop box in metres, cloud frame")
    p.add_argument("--samples", type=int, help="number of sample points")
    p.add_argument("--voxel-size", type=float, help="voxel grid edge in metres (0: off)")
    p.add_argument("--table-plane", action="store_true", help="fit a table plane and sample only above it")
    p.add_argument("--approach", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="keep hands whose approach is within --approach-max-angle-deg of this direction")
    p.add_argument("--approach-max-angle-deg", type=float, help="cone half-angle in degrees (default 90)")
    p.add_argument("--roi-box", nargs=6, type=float, metavar=("XMIN", "XMAX", "YMIN", "YMAX", "ZMIN", "ZMAX"),
                   help="sample only inside this box (metres)")
    p.add_argument("--intrinsics", metavar="JSON", help="intrinsics for a depth image: fx fy cx cy or K, [depth_scale]")
    p.add_argument("--fx", type=float)
    p.add_argument("--fy", type=float)
    p.add_argument("--cx", type=float)
    p.add_argument("--cy", type=float)
    p.add_argument("--depth-scale", type=float,
                   help="metres per depth unit (default 0.001 for PNG, 1 for NPY/NPZ)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--obstacle", action="append", metavar="MESH",
                   help="mesh file (obj, stl, ply, off; metres, cloud frame) the hand must not touch, e.g. a bin; repeatable")
    p.add_argument("-o", "--output", metavar="FILE", help="write the grasp JSON here")


def _one_line(text: str) -> str:
    return " ".join(line.strip() for line in text.splitlines() if line.strip())


class _Parser(argparse.ArgumentParser):
    """argparse's errors as one line (no usage block), status 2, like every other bad input."""

    def error(self, message):
        self.exit(2, f"gpd: error: {_one_line(message)} (see '{self.prog} --help')\n")


def _finite(name, values):
    if values is not None and not all(math.isfinite(v) for v in values):
        raise GpdInputError(f"{name}: values must be finite, got {list(values)}")


def _box(name, values):
    """A finite ``xmin xmax ymin ymax zmin zmax`` box with each min below its max."""
    if values is None:
        return None
    _finite(name, values)
    if not all(values[i] < values[i + 1] for i in (0, 2, 4)):
        raise GpdInputError(f"{name}: each min must be below its max, got {list(values)}")
    return tuple(values)


def _config_from_args(args):
    from .config import Config, load_yaml

    cfg = load_yaml(args.config) if args.config else Config()
    workspace = _box("--workspace", args.workspace)
    _finite("--approach", args.approach)
    pre, search, table = cfg.preprocess, cfg.search, cfg.table_plane

    if workspace is not None:
        pre = dataclasses.replace(pre, workspace=workspace)
    if args.voxel_size is not None:
        if not (args.voxel_size >= 0 and math.isfinite(args.voxel_size)):
            raise GpdInputError(f"--voxel-size: must be >= 0 metres, got {args.voxel_size}")
        pre = dataclasses.replace(pre, voxel_size=args.voxel_size)
    if args.samples is not None:
        if args.samples < 0:
            raise GpdInputError(f"--samples: must be >= 0, got {args.samples}")
        search = dataclasses.replace(search, num_samples=args.samples)
    if args.approach is not None:
        if not any(args.approach):
            raise GpdInputError(f"--approach: must be a non-zero direction, got {list(args.approach)}")
        search = dataclasses.replace(search, approach_direction=tuple(args.approach))
    if args.approach_max_angle_deg is not None:
        if not 0 <= args.approach_max_angle_deg <= 180:
            raise GpdInputError(f"--approach-max-angle-deg: must be within [0, 180] degrees, "
                                f"got {args.approach_max_angle_deg}")
        search = dataclasses.replace(search, approach_max_angle_deg=args.approach_max_angle_deg)
    if args.table_plane:
        table = dataclasses.replace(table, enabled=True)
    return cfg.replace(preprocess=pre, search=search, table_plane=table)


def _intrinsics_from_args(args):
    """Intrinsics from --intrinsics or --fx/--fy/--cx/--cy; a depth_scale of None (no
    --depth-scale, none in the JSON) lets each depth file use its own default (PNG: mm, NPY: m)."""
    from .io.clouds import Intrinsics

    scale = args.depth_scale
    if scale is not None and not (math.isfinite(scale) and scale > 0):
        raise GpdInputError(f"--depth-scale: must be positive metres per unit, got {scale}")
    if args.intrinsics:
        intr = Intrinsics.from_json(args.intrinsics)
        return intr if scale is None else intr.with_depth_scale(scale)
    flags = (args.fx, args.fy, args.cx, args.cy)
    if any(f is not None for f in flags):
        if any(f is None for f in flags):
            raise GpdInputError("--fx/--fy/--cx/--cy: give all four")
        try:
            return Intrinsics(args.fx, args.fy, args.cx, args.cy, scale)
        except GpdInputError as e:
            raise GpdInputError(f"--fx/--fy/--cx/--cy: {e}") from None
    return None


def _print_summary(result, out=sys.stdout, top: int = 10):
    g = result.grasps
    print(f"{len(g)} candidates from {len(result.sample_indices)} samples on {len(result.cloud)} points "
          f"({', '.join(f'{k} {v:.3f} s' for k, v in result.timing_s.items())})", file=out)
    if result.message:
        print(f"no candidates: {result.message}", file=out)
    names = {-1: "?", 0: "none", 1: "half", 2: "full"}
    for m in range(min(top, len(g))):
        p, a = g.position[m], g.approach[m]
        print(f"  {m:3d}  pos [{p[0]:+.3f} {p[1]:+.3f} {p[2]:+.3f}]  approach [{a[0]:+.2f} {a[1]:+.2f} {a[2]:+.2f}]  "
              f"width {g.width[m] * 1000:5.1f} mm  antipodal {names[int(g.antipodal[m])]}", file=out)


def _write_result(path, result, cfg, extra=None):
    from .io.grasps import grasps_to_dict, write_json_atomic

    write_json_atomic(path, grasps_to_dict(result.grasps, result.timing_s, cfg.to_dict(),
                                           {"message": result.message, **(extra or {})}))


def cmd_candidates(args) -> int:

    from .pipeline import find_candidates

    _check_output_path("-o", args.output)
    cfg = _config_from_args(args)
    cloud, roi, obstacles, load_s = _load_inputs(args)
    result = find_candidates(cloud, cfg, np.random.default_rng(args.seed), roi=roi, obstacles=obstacles)
    result = _with_timing(result, load_s)
    _print_summary(result)
    if args.output:
        _write_result(args.output, result, cfg, {"clouds": list(args.clouds), "seed": args.seed})
        print(f"wrote {args.output}")
    return 0


def _load_inputs(args):
    """The cloud(s), region of interest, obstacle meshes and the seconds loading took; every
    option is checked before any file is read."""
    from .io.clouds import load_clouds
    from .roi import RegionOfInterest

    for cam in args.camera or ():
        _finite("--camera", cam)
    roi_box = _box("--roi-box", args.roi_box)
    intrinsics = _intrinsics_from_args(args)
    obstacles = [_load_mesh(path) for path in args.obstacle or ()]
    t = time.perf_counter()
    cloud = load_clouds(args.clouds, args.camera, intrinsics)
    load_s = time.perf_counter() - t
    if len(cloud) == 0:
        raise GpdInputError(f"{', '.join(args.clouds)}: no finite points in the cloud")
    return cloud, (RegionOfInterest.from_box(roi_box) if roi_box else None), obstacles, load_s


def _load_mesh(path):
    import trimesh

    if not os.path.isfile(path):
        raise GpdInputError(f"--obstacle {path}: no such file")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for unreadable files
        raise GpdInputError(f"--obstacle {path}: cannot read mesh ({' '.join(str(e).split())[:120]})") from None
    if len(getattr(mesh, "faces", ())) == 0:
        raise GpdInputError(f"--obstacle {path}: mesh has no faces")
    return mesh


def _with_timing(result, load_s):
    return dataclasses.replace(result, timing_s={"load": load_s, **result.timing_s})


def cmd_demo(args) -> int:
    from .config import Config, PreprocessConfig, TablePlaneConfig
    from .pipeline import run_detection
    from .synthetic import DEMO_WORKSPACE, demo_scene

    os.makedirs(args.out_dir, exist_ok=True)
    args.output = os.path.join(args.out_dir, "grasps.json")
    args.html = os.path.join(args.out_dir, "view.html")
    args.png = None
    args.scorer, args.model, args.threads = None, None, None
    rng = np.random.default_rng(args.seed)
    t = time.perf_counter()
    cloud, meshes = demo_scene(rng)
    render_s = time.perf_counter() - t
    cfg = Config(preprocess=PreprocessConfig(workspace=DEMO_WORKSPACE), table_plane=TablePlaneConfig(enabled=True))
    scorer, cfg, scorer_name = scorer_from_args(args, cfg)
    print(f"synthetic scene: {', '.join(k for k in meshes if k != 'table')} on a table; "
          f"{len(cloud)} points from a camera at {cloud.camera_positions[0].round(3).tolist()}")
    det = run_detection(cloud, cfg, scorer, rng)
    det = dataclasses.replace(det, timing_s={"render": render_s, **det.timing_s})
    _print_detection(det, scorer_name)
    _write_detection(args, det, cfg, {"scene": "synthetic demo", "seed": args.seed, "scorer": scorer_name,
                                      "title": "gpd demo"})
    return 0


def scorer_from_args(args, cfg):
    """The scorer and the config it needs: a model adopts its own image settings unless the
    config chose other ones (then they must match, or the model is refused)."""
    from .config import ImageConfig
    from .scoring.scorers import AntipodalScorer, LeNetScorer, parse_reflections

    reflections = parse_reflections("--reflect", getattr(args, "reflect", None) or "none")
    if args.scorer == "antipodal":
        if args.model:
            raise GpdInputError("--model and --scorer antipodal: choose one")
        if reflections:
            raise GpdInputError("--reflect and --scorer antipodal: the antipodal test scores no images")
        return AntipodalScorer(), cfg, "antipodal test"
    path = args.model
    if path is None:
        path = shipped_model_path()
        if not os.path.isfile(path):
            if args.scorer == "lenet":
                raise GpdInputError(f"--scorer lenet: no model given and none shipped at {path}")
            if reflections:
                raise GpdInputError(f"--reflect: no model given and none shipped at {path}")
            print("note: no model is shipped in models/ yet; scoring with the antipodal test "
                  "(give --model PATH to use a network)", file=sys.stderr)
            return AntipodalScorer(), cfg, "antipodal test"
    scorer = LeNetScorer.from_path(path, threads=args.threads, reflections=reflections)
    if cfg.image == ImageConfig():
        cfg = cfg.replace(image=scorer.image_config)
    scorer.check_compatible(cfg.image, cfg.hand)
    return scorer, cfg, f"model {path}" + (f" averaged over reflections {','.join(reflections)}" if reflections else "")


def _selection_from_args(args, cfg):
    sel = cfg.selection
    if args.top is not None:
        if args.top < 1:
            raise GpdInputError(f"--top: must be >= 1, got {args.top}")
        sel = dataclasses.replace(sel, top_k=args.top)
    return cfg.replace(selection=sel)


def _print_detection(det, scorer_name, out=sys.stdout):
    c = det.candidates
    timing = ", ".join(f"{k} {v:.3f} s" for k, v in det.timing_s.items())
    print(f"{len(det.scored)} candidates from {len(c.sample_indices)} samples on {len(c.cloud)} points, "
          f"scored by the {scorer_name} ({timing})", file=out)
    if det.message:
        print(f"no grasps: {det.message}", file=out)
        return
    g = det.grasps
    print(f"{'rank':>4}  {'score':>6}  {'position (m)':^26}  {'approach':^20}  width", file=out)
    for m in range(len(g)):
        p, a = g.position[m], g.approach[m]
        print(f"{m + 1:4d}  {g.score[m]:6.3f}  [{p[0]:+.3f} {p[1]:+.3f} {p[2]:+.3f}]  "
              f"[{a[0]:+.2f} {a[1]:+.2f} {a[2]:+.2f}]  {g.width[m] * 1000:5.1f} mm", file=out)


def _write_detection(args, det, cfg, extra):
    from .io.grasps import grasps_to_dict, write_json_atomic

    sel = det.selection
    if args.output:
        data = grasps_to_dict(det.grasps, det.timing_s, cfg.to_dict(), {"message": det.message, **extra},
                              per_grasp={"rank": np.arange(1, len(det.grasps) + 1), "utility": sel.utility,
                                         "cluster_size": sel.cluster_size})
        data["selection_counts"] = dict(sel.counts)
        write_json_atomic(args.output, data)
        print(f"wrote {args.output}")
    if args.html or args.png:
        from . import viz

        pts = det.candidates.cloud.points
        if args.html:
            viz.write_html(args.html, pts, det.grasps, cfg.hand, title=extra.get("title", "gpd detect"))
            print(f"wrote {args.html}")
        if args.png:
            viz.write_png(args.png, pts, det.grasps, cfg.hand)
            print(f"wrote {args.png}")


def cmd_detect(args) -> int:
    from .pipeline import run_detection

    for flag, path in (("-o", args.output), ("--html", args.html), ("--png", args.png)):
        _check_output_path(flag, path)
    if args.threads is not None and args.threads < 1:
        raise GpdInputError(f"--threads: must be >= 1, got {args.threads}")
    cfg = _selection_from_args(args, _config_from_args(args))
    scorer, cfg, scorer_name = scorer_from_args(args, cfg)
    seeder = _seeder_from_args(args)
    cloud, roi, obstacles, load_s = _load_inputs(args)
    extra = {"clouds": list(args.clouds), "seed": args.seed, "scorer": scorer_name}
    timing = {"load": load_s}
    if seeder is not None:
        t = time.perf_counter()
        roi, extra["seeding"] = _seed_roi(args, seeder, roi)
        timing["seed_circles"] = time.perf_counter() - t
    det = run_detection(cloud, cfg, scorer, np.random.default_rng(args.seed), roi=roi, obstacles=obstacles)
    det = dataclasses.replace(det, timing_s={**timing, **det.timing_s})
    _print_detection(det, scorer_name)
    _write_detection(args, det, cfg, extra)
    return 0


def _seeder_from_args(args):
    """The circle detector for --seed-image (checked before any cloud is read), or None."""
    if args.seed_image is None:
        for flag, v in (("--circle-model", args.circle_model), ("--seed-radius", args.seed_radius)):
            if v is not None:
                raise GpdInputError(f"{flag}: only with --seed-image")
        return None
    if len(args.clouds) != 1:
        raise GpdInputError("--seed-image: needs exactly one cloud, the depth image the RGB image is registered to")
    if args.seed_radius is not None and not (math.isfinite(args.seed_radius) and args.seed_radius > 0):
        raise GpdInputError(f"--seed-radius: must be positive metres, got {args.seed_radius}")
    if not 0 <= args.seed_threshold <= 1:
        raise GpdInputError(f"--seed-threshold: must be in [0, 1], got {args.seed_threshold}")
    from .graspcnn.checkpoint import load_circle_model
    from .shipped import shipped_circle_model_path

    path = args.circle_model or shipped_circle_model_path()
    if not os.path.exists(path):
        raise GpdInputError(f"{path}: no such circle model (see `gpd train-circles`)")
    return load_circle_model(path)


def _seed_roi(args, detector, roi):
    """GraspCNN circles on --seed-image, back-projected through the cloud's depth image, as seed
    points of the region of interest (intersected with --roi-box); the whole region when no
    circle lands on valid depth."""
    from .graspcnn.seeding import load_seed_image, seed_from_image
    from .io.clouds import load_depth_image
    from .roi import RegionOfInterest

    depth, intr = load_depth_image(args.clouds[0], _intrinsics_from_args(args))
    rgb = load_seed_image(args.seed_image)
    try:
        seeds, circles, prob = seed_from_image(detector, rgb, depth, intr, threshold=args.seed_threshold,
                                               radius=args.seed_radius)
    except GpdInputError as e:
        raise GpdInputError(f"--seed-image {args.seed_image}: {e}") from None
    info = {"image": args.seed_image, "circles": len(circles), "threshold": args.seed_threshold}
    if seeds is None:
        print(f"seeding: no circle at p >= {args.seed_threshold:g} with depth in {args.seed_image}; "
              f"searching the whole region")
        info["seeds"] = 0
        return roi, info
    info.update(seeds=len(seeds.seeds), radius=seeds.radius, circle_list=[
        {"x": float(c[0]), "y": float(c[1]), "d": float(c[2]), "theta": float(c[3]), "score": float(p)}
        for c, p in zip(circles, prob)])
    print(f"seeding: {len(circles)} circles, {len(seeds.seeds)} seeds of radius {seeds.radius:.3f} m")
    if roi is not None:
        seeds = RegionOfInterest(box=roi.box, seeds=seeds.seeds, radius=seeds.radius)
    return seeds, info


def cmd_config(args) -> int:
    import yaml

    from .config import Config

    sys.stdout.write("# gpd configuration: lengths in metres, angles in degrees where named *_deg\n")
    sys.stdout.write(yaml.safe_dump(Config().to_dict(), sort_keys=False))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gpd", description="Grasp Pose Detection in point clouds")
    parser.add_argument("-v", "--verbose", action="store_true", help="log each stage")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("candidates", help="search hand candidates in a cloud (steps 1-3 of Algorithm 1)")
    p.add_argument("clouds", nargs="+", metavar="CLOUD",
                   help="cloud file(s): .pcd .ply .npy .npz .png (depth); several are merged, one camera each")
    _add_cloud_options(p)
    p.set_defaults(func=cmd_candidates)
    p = sub.add_parser("detect", help="detect grasps in a cloud (Algorithm 1, steps 1-6)")
    p.add_argument("clouds", nargs="+", metavar="CLOUD",
                   help="cloud file(s): .pcd .ply .npy .npz .png (depth); several are merged, one camera each")
    _add_cloud_options(p)
    p.add_argument("--model", metavar="PATH", help="LeNet checkpoint (default: the model shipped in models/)")
    p.add_argument("--scorer", choices=("lenet", "antipodal"),
                   help="antipodal: score by the geometric test alone, no network")
    p.add_argument("--reflect", metavar="NAMES",
                   help="also score each hand on the images of its frame reflected across its closing plane "
                        "(closing), its fingers' middle plane (axis) or both (closing+axis), comma separated, and "
                        "average the network's probabilities (default none: each hand's own image)")
    p.add_argument("--top", type=int, help="grasps to keep (default 10)")
    p.add_argument("--threads", type=int, help="CPU threads for the network (default: all)")
    p.add_argument("--html", metavar="FILE", help="write an interactive 3-D view (self-contained HTML)")
    p.add_argument("--png", metavar="FILE", help="write a static picture of the same view")
    p.add_argument("--seed-image", metavar="RGB",
                   help="sample only near GraspCNN circles found in this RGB image (PNG, or an .npz capture's "
                        "'image'), registered to the cloud's depth image")
    p.add_argument("--circle-model", metavar="PATH", help="GraspCNN model for --seed-image "
                                                          "(default: models/graspcnn_cornell.pt)")
    p.add_argument("--seed-threshold", type=float, default=0.4, help="circle probability for a seed (default 0.4)")
    p.add_argument("--seed-radius", type=float,
                   help="metres around each seed (default: the circles' median radius, 0.01-0.05)")
    p.set_defaults(func=cmd_detect)
    p = sub.add_parser("demo", help="detect grasps in the built-in synthetic scene; writes grasps.json and view.html")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out-dir", default=os.path.join("data", "demo"), help="where to write (default data/demo)")
    p.set_defaults(func=cmd_demo)
    from .dataset.build import add_dataset_parser
    from .train import add_train_parser

    add_dataset_parser(sub)
    add_train_parser(sub)
    from .graspcnn.commands import add_graspcnn_parsers

    add_graspcnn_parsers(sub)
    from .bench.commands import add_bench_parser

    add_bench_parser(sub)
    p = sub.add_parser("config", help="print the default configuration as YAML")
    p.set_defaults(func=cmd_config)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING, format="%(name)s: %(message)s")
    try:
        with sigterm_interrupts():  # a `kill` cleans up as Ctrl-C does: no half-written files, no orphaned workers
            return args.func(args)
    except GpdInputError as e:
        print(f"gpd: error: {_one_line(str(e))}", file=sys.stderr)
        return 2
    except Terminated:
        print("gpd: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print("gpd: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
