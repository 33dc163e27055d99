"""Synthetic Cornell-format training images for GraspCNN, rendered from object meshes with
ground-truth circles projected from labelled 3-D grasps.

One scene (:func:`render_circle_scene`): the mesh rests on a table (the plane z = 0 of the world
frame, z up), seen from above by a near top-down camera (:class:`gpd.dataset.render.DepthSensor`,
optical frame x right, y down, z forward). The depth view is rendered and searched for hand
candidates as :func:`gpd.dataset.build.build_object` does; every candidate whose approach lies
within ``max_approach_deg`` of the viewing direction is labelled on the full meshes (object and
table: a hand touching the table is a negative) with
:func:`gpd.dataset.labels.ground_truth_labels`, then projected into the image as an oriented
diameter circle (conventions of :mod:`gpd.graspcnn.circles`). The RGB image is a Lambertian
rendering of the same ray casts (random object colour, light table with texture, cast shadows,
pixel noise).

:func:`write_cornell_dir` writes such scenes as ``pcdNNNNr.png`` + ``pcdNNNNcpos.txt`` +
``pcdNNNNcneg.txt``, which :func:`gpd.graspcnn.cornell.load_cornell` reads unchanged.

Every random choice comes from the caller's ``numpy.random.Generator``: the same seed gives the
same scene and the same file bytes.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace

import numpy as np

from ..config import Config
from ..dataset.render import DepthSensor
from ..types import Grasps, HandGeometry
from .circles import circles_to_rectangles, wrap_angle


@dataclass(frozen=True)
class CircleRenderConfig:
    """How a synthetic circle scene is made. Lengths in metres, angles in degrees.

    distance: (min, max) camera distance from the look-at point (object centre + jitter).
    max_tilt_deg: largest angle between the optical axis and straight down.
    target_jitter: the look-at point is the object's centre plus a uniform xy offset of up to
        this much, so the object is not always in the image centre.
    stable_pose: rest the object on a face of its convex hull on which it is statically stable
        (drawn with probability proportional to the solid angle the face subtends at the centre
        of mass); False: a uniformly random orientation dropped onto the table (lowest vertex at
        z = 0), as unstable as it comes.
    samples: candidate-search samples per view (``SearchConfig.num_samples``).
    max_approach_deg: hands whose approach is further than this from the viewing direction (the
        camera z axis) are not kept: a 2-D circle stands for a near top-down grasp only.
    opening_margin: the circle's 3-D opening is ``min(width + opening_margin, max_opening)``.
    min_height: samples are drawn only from points at least this far above the table.
    table_size, table_thickness: the rendered table, a box with its top at z = 0.
    label_margin: the table used for labelling spans the object's footprint plus this margin
        (a hand cannot reach further; a smaller box keeps the surface sampling cheap).
    ambient: (min, max) ambient light fraction.
    light_elevation_deg: (min, max) elevation of the directional light above the table.
    table_grey: (min, max) table albedo; ``table_tint`` per-channel relative spread;
        ``table_texture`` relative amplitude of its per-pixel and blotchy albedo noise.
    object_albedo: (min, max) per-channel object albedo.
    pixel_noise: standard deviation of the Gaussian pixel noise, 8-bit levels.
    sensor: the depth camera (its intrinsics are the RGB camera's too).
    """

    distance: tuple[float, float] = (0.45, 0.65)
    max_tilt_deg: float = 15.0
    target_jitter: float = 0.03
    stable_pose: bool = True
    samples: int = 200
    max_approach_deg: float = 30.0
    opening_margin: float = 0.02
    min_height: float = 0.005
    table_size: float = 2.0
    table_thickness: float = 0.02
    label_margin: float = 0.25
    ambient: tuple[float, float] = (0.3, 0.5)
    light_elevation_deg: tuple[float, float] = (35.0, 90.0)
    table_grey: tuple[float, float] = (0.75, 0.95)
    table_tint: float = 0.03
    table_texture: float = 0.03
    object_albedo: tuple[float, float] = (0.1, 0.85)
    pixel_noise: float = 2.0
    sensor: DepthSensor = field(default_factory=DepthSensor)

    def __post_init__(self):
        if not 0 < self.distance[0] <= self.distance[1]:
            raise ValueError(f"distance: need 0 < min <= max metres, got {self.distance}")
        if not 0 <= self.max_tilt_deg < 90 or not 0 < self.max_approach_deg <= 90:
            raise ValueError("max_tilt_deg must lie in [0, 90) and max_approach_deg in (0, 90]")
        if self.sensor.subsample != 1:
            raise ValueError("the circle renderer needs a full-resolution sensor (subsample 1)")


@dataclass(frozen=True, eq=False)
class RenderedCircleScene:
    """One synthetic image with its ground truth.

    Attributes:
        rgb: (H, W, 3) uint8 image (H, W = 480, 640 with the default sensor).
        depth: (H, W) float32 metres, the sensor's (noisy) depth the candidates were searched in,
            0 where there is no return.
        circles: (K, 4) positive circles ``[x, y, d, theta]`` (pixels, radians; see
            :mod:`gpd.graspcnn.circles`), row k from ``positive_hands[k]``.
        negatives: (L, 4) negative circles, row l from ``negative_hands[l]``.
        T_world_camera: (4, 4) camera pose, optical frame; world z up, table top at z = 0.
        mask: (H, W) bool, the pixels whose (exact, noise-free) ray hits the object.
        positive_hands, negative_hands: the hands (world frame) the circles were projected from.
        object_mesh: the object as placed in the world (trimesh, metres).
        sensor: the camera (pinhole intrinsics of both images).
    """

    rgb: np.ndarray
    depth: np.ndarray
    circles: np.ndarray
    negatives: np.ndarray
    T_world_camera: np.ndarray
    mask: np.ndarray
    positive_hands: Grasps
    negative_hands: Grasps
    object_mesh: object
    sensor: DepthSensor


# ---------------------------------------------------------------- geometry of the scene

def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """(3, 3) rotation drawn uniformly (a normalised Gaussian quaternion)."""
    q = rng.standard_normal(4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _rotation_to(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) the shortest rotation taking unit vector ``a`` to unit vector ``b``."""
    v, c = np.cross(a, b), float(np.dot(a, b))
    if c < -1 + 1e-12:  # opposite: half a turn about any axis normal to a
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1 + c)


def _yaw(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _hull_centroid(hull) -> np.ndarray:
    """(3,) centre of mass of a scipy ConvexHull as a uniform solid."""
    p = hull.points
    apex = p[hull.vertices].mean(axis=0)
    tri = p[hull.simplices]  # (F, 3, 3)
    vol = np.abs(np.einsum("ij,ij->i", tri[:, 0] - apex, np.cross(tri[:, 1] - apex, tri[:, 2] - apex))) / 6
    cent = (tri.sum(axis=1) + apex) / 4
    return (vol[:, None] * cent).sum(axis=0) / max(vol.sum(), 1e-300)


def _is_stable(points: np.ndarray, plane: np.ndarray, com: np.ndarray, tol: float = 1e-4) -> bool:
    """Whether ``com`` (3,) projects strictly inside the support polygon: the convex hull of the
    ``points`` (N, 3) within ``tol`` metres of ``plane`` (4,) = (outward unit normal, offset)."""
    from scipy.spatial import ConvexHull, QhullError

    n = plane[:3]
    support = points[np.abs(points @ n + plane[3]) <= tol]
    if len(support) < 3:
        return False
    e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    uv = np.column_stack([support @ e1, support @ e2])
    try:
        eq = ConvexHull(uv).equations
    except (QhullError, ValueError):
        return False
    p = np.array([com @ e1, com @ e2])
    return bool(np.all(eq[:, :2] @ p + eq[:, 2] < 0))


def stable_rotation(vertices: np.ndarray, rng: np.random.Generator, tries: int = 100) -> np.ndarray:
    """(3, 3) rotation putting the object (``vertices`` (V, 3), metres) on a statically stable
    face of its convex hull, facing the world's -z, followed by a random yaw.

    The face is where a ray from the hull's centre of mass in a uniformly random direction
    leaves the hull; directions whose face is unstable are redrawn (at most ``tries``, then the
    last face is taken). A flat object (no 3-D hull) gets a uniformly random rotation instead.
    """
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(np.asarray(vertices, dtype=np.float64))
    except QhullError:
        return random_rotation(rng)
    com = _hull_centroid(hull)
    eq = hull.equations  # (F, 4): n . x + d <= 0 inside, n outward unit
    plane = eq[0]
    for _ in range(tries):
        u = rng.standard_normal(3)
        u /= np.linalg.norm(u)
        nu = eq[:, :3] @ u
        t = np.where(nu > 1e-12, -(eq[:, :3] @ com + eq[:, 3]) / np.where(nu > 1e-12, nu, 1.0), np.inf)
        plane = eq[int(np.argmin(t))]
        if _is_stable(hull.points[hull.vertices], plane, com):
            break
    return _yaw(float(rng.uniform(0, 2 * np.pi))) @ _rotation_to(plane[:3], np.array([0.0, 0.0, -1.0]))


def place_on_table(mesh, rng: np.random.Generator, stable: bool = True):
    """A copy of ``mesh`` (trimesh, metres) rotated (:func:`stable_rotation`, or a uniformly random
    rotation when ``stable`` is False) and translated so its lowest vertex touches z = 0 and its
    bounding box is centred on the world's z axis."""
    import trimesh

    v = np.asarray(mesh.vertices, dtype=np.float64)
    R = stable_rotation(v, rng) if stable else random_rotation(rng)
    w = v @ R.T
    lo, hi = w.min(axis=0), w.max(axis=0)
    w = w - np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    return trimesh.Trimesh(vertices=w, faces=np.asarray(mesh.faces), process=False)


def table_box(centre_xy, size: float, thickness: float):
    """A box table (trimesh), ``size`` x ``size`` metres around ``centre_xy`` (2,), top at z = 0."""
    import trimesh

    box = trimesh.creation.box((size, size, thickness))
    box.apply_translation([float(centre_xy[0]), float(centre_xy[1]), -thickness / 2])
    return box


def camera_pose(bounds: np.ndarray, rng: np.random.Generator, cfg: CircleRenderConfig) -> np.ndarray:
    """(4, 4) ``T_world_camera`` (optical frame) looking down at the object with axis-aligned
    ``bounds`` (2, 3): from ``cfg.distance`` metres, tilted up to ``cfg.max_tilt_deg`` from vertical
    (uniform on the spherical cap), with a random roll about the optical axis."""
    from ..synthetic import look_at

    centre = bounds.mean(axis=0)
    target = centre + np.array([*rng.uniform(-cfg.target_jitter, cfg.target_jitter, size=2), 0.0])
    cos_tilt = rng.uniform(math.cos(math.radians(cfg.max_tilt_deg)), 1.0)
    azimuth = rng.uniform(0, 2 * np.pi)
    dist = rng.uniform(*cfg.distance)
    roll = rng.uniform(0, 2 * np.pi)
    s = math.sqrt(max(1 - cos_tilt ** 2, 0.0))
    eye = target + dist * np.array([s * math.cos(azimuth), s * math.sin(azimuth), cos_tilt])
    # a horizontal "up" hint is never parallel to a near-vertical view; it sets the roll
    return look_at(eye, target, up=(math.cos(roll), math.sin(roll), 0.0))


def project(points: np.ndarray, T_world_camera: np.ndarray, sensor: DepthSensor) -> np.ndarray:
    """(N, 2) pixel ``[x, y]`` (column, row) of world ``points`` (N, 3) through the pinhole
    ``sensor`` at ``T_world_camera``."""
    pc = (np.asarray(points, dtype=np.float64).reshape(-1, 3) - T_world_camera[:3, 3]) @ T_world_camera[:3, :3]
    return np.column_stack([sensor.fx * pc[:, 0] / pc[:, 2] + sensor.cx, sensor.fy * pc[:, 1] / pc[:, 2] + sensor.cy])


# ---------------------------------------------------------------- RGB

def _pixel_rays_world(T: np.ndarray, sensor: DepthSensor) -> np.ndarray:
    """(H*W, 3) world ray directions (unit camera z) of every pixel, row-major."""
    v, u = np.mgrid[0:sensor.height, 0:sensor.width].astype(np.float64)
    d = np.stack([(u - sensor.cx) / sensor.fx, (v - sensor.cy) / sensor.fy, np.ones_like(u)], axis=-1)
    return d.reshape(-1, 3) @ T[:3, :3].T


def shade(scene, T_world_camera: np.ndarray, rng: np.random.Generator,
          cfg: CircleRenderConfig) -> tuple[np.ndarray, np.ndarray]:
    """Lambertian RGB of a :class:`gpd.dataset.render.MeshScene` whose mesh 0 is the object and
    mesh 1 the table: ``(rgb (H, W, 3) uint8, object mask (H, W) bool)``.

    One directional light from above (random azimuth, elevation in ``cfg.light_elevation_deg``)
    with cast shadows, plus ambient; random object albedo; light, slightly tinted, textured table;
    Gaussian pixel noise. Pixels that hit nothing are shaded as unlit table.
    """
    from scipy import ndimage

    h, w = cfg.sensor.height, cfg.sensor.width
    eye = T_world_camera[:3, 3]
    d = _pixel_rays_world(T_world_camera, cfg.sensor)
    hit = scene.cast(np.broadcast_to(eye, d.shape), d)
    ok = np.isfinite(hit["t"])
    n = hit["normals"].astype(np.float64)
    n = np.where((np.einsum("ij,ij->i", n, d) > 0)[:, None], -n, n)  # face the camera
    elev, azim = np.radians(rng.uniform(*cfg.light_elevation_deg)), rng.uniform(0, 2 * np.pi)
    light = np.array([math.cos(elev) * math.cos(azim), math.cos(elev) * math.sin(azim), math.sin(elev)])
    ambient = rng.uniform(*cfg.ambient)
    p = eye + d[ok] * hit["t"][ok, None] + 5e-4 * n[ok]
    shadow = np.zeros(h * w, bool)
    shadow[ok] = np.isfinite(scene.cast(p, np.broadcast_to(light, p.shape))["t"])
    lambert = np.where(ok & ~shadow, np.clip(n @ light, 0.0, 1.0), 0.0)
    intensity = ambient + (1 - ambient) * lambert
    obj = ok & (hit["geometry"] == 0)
    obj_colour = rng.uniform(*cfg.object_albedo, size=3)
    table_colour = rng.uniform(*cfg.table_grey) * (1 + rng.uniform(-cfg.table_tint, cfg.table_tint, size=3))
    blotch = ndimage.gaussian_filter(rng.standard_normal((h, w)), 6.0)
    blotch /= max(float(blotch.std()), 1e-12)
    texture = 1 + cfg.table_texture * (0.5 * rng.standard_normal((h, w)) + blotch)
    albedo = np.where(obj[:, None], obj_colour, table_colour * texture.reshape(-1, 1))
    rgb = 255.0 * albedo * intensity[:, None] + cfg.pixel_noise * rng.standard_normal((h * w, 3))
    return np.clip(np.round(rgb), 0, 255).astype(np.uint8).reshape(h, w, 3), obj.reshape(h, w)


# ---------------------------------------------------------------- ground truth

def search_config(T_world_camera: np.ndarray, bounds: np.ndarray, cfg: CircleRenderConfig,
                  base: Config | None = None) -> Config:
    """The pipeline settings a view is searched with: :func:`gpd.dataset.build.detection_config`
    (``cfg.samples`` samples) with the cloud cropped to the object's ``bounds`` (2, 3) plus the
    lateral reach of a hand tilted up to ``cfg.max_approach_deg`` (the table further out cannot
    touch a kept hand; normal estimation on it would dominate the time), and only hands within
    ``cfg.max_approach_deg`` of the viewing direction."""
    from ..dataset.build import detection_config

    base = base if base is not None else detection_config(samples=cfg.samples)
    hand = base.hand
    tilt = math.sin(math.radians(cfg.max_approach_deg))
    reach = hand.outer_diameter / 2 + (hand.depth + hand.palm_depth) * tilt + 0.02
    lo, hi = bounds[0] - reach, bounds[1] + reach
    ws = (lo[0], hi[0], lo[1], hi[1], -0.05, hi[2])
    search = replace(base.search, approach_direction=tuple(T_world_camera[:3, 2]),
                     approach_max_angle_deg=cfg.max_approach_deg)
    return replace(base, preprocess=replace(base.preprocess, workspace=ws), search=search)


def labelled_hands(cloud, obj, bounds: np.ndarray, config: Config, rng: np.random.Generator,
                   cfg: CircleRenderConfig) -> tuple[Grasps, np.ndarray]:
    """Candidates in ``cloud`` (world frame) sampled on the object above the table, and their
    (M,) int8 ground-truth labels on the object ``obj`` and a table around it."""
    from ..dataset.labels import ground_truth_labels
    from ..pipeline import find_candidates
    from ..roi import RegionOfInterest

    box = (bounds[0, 0] - 0.01, bounds[1, 0] + 0.01, bounds[0, 1] - 0.01, bounds[1, 1] + 0.01,
           cfg.min_height, bounds[1, 2] + 0.01)
    cand = find_candidates(cloud, config, rng, roi=RegionOfInterest.from_box(box), label=False)
    span = float(np.max(bounds[1, :2] - bounds[0, :2])) + 2 * cfg.label_margin
    table = table_box(bounds.mean(axis=0)[:2], span, cfg.table_thickness)
    labels = ground_truth_labels(cand.grasps, [obj, table], rng, config.hand, config.antipodal)
    return cand.grasps, labels


def hand_circles(grasps: Grasps, T_world_camera: np.ndarray, sensor: DepthSensor, hand: HandGeometry,
                 opening_margin: float = 0.02) -> np.ndarray:
    """(M, 4) circles of hands (world frame): centre = projection of the middle of the closing
    region ``position + depth / 2 * approach``; diameter and angle from the projections of the
    opening's endpoints ``centre +/- o / 2 * binormal``, ``o = min(width + opening_margin,
    hand.max_opening)`` metres."""
    c = grasps.position + (hand.depth / 2) * grasps.approach
    o = np.minimum(grasps.width + opening_margin, hand.max_opening)
    half = (o / 2)[:, None] * grasps.binormal
    uv = project(c, T_world_camera, sensor)
    diff = project(c + half, T_world_camera, sensor) - project(c - half, T_world_camera, sensor)
    theta = wrap_angle(np.arctan2(-diff[:, 1], diff[:, 0]))
    return np.column_stack([uv, np.linalg.norm(diff, axis=1), theta]).reshape(-1, 4)


def render_circle_scene(mesh, rng: np.random.Generator, *, config: CircleRenderConfig = CircleRenderConfig(),
                        pipeline: Config | None = None) -> RenderedCircleScene:
    """Render one synthetic Cornell-style image of ``mesh`` with its ground-truth circles.

    Args:
        mesh: the object (``vertices``, ``faces``, metres, outward normals: e.g.
            ``gpd.dataset.meshes.load_mesh(path).mesh``); not changed.
        rng: every random choice (pose, camera, light, colours, sensor noise, search, labels).
        config: the scene and image settings.
        pipeline: the candidate-search settings before the per-view crop and approach limit;
            default :func:`gpd.dataset.build.detection_config` with ``config.samples`` samples.

    Circles whose centre falls outside the image are dropped.
    """
    from ..dataset.render import MeshScene, render_view

    obj = place_on_table(mesh, rng, config.stable_pose)
    bounds = np.asarray(obj.bounds, dtype=np.float64)
    T = camera_pose(bounds, rng, config)
    scene = MeshScene([obj, table_box(bounds.mean(axis=0)[:2], config.table_size, config.table_thickness)])
    view = render_view(scene, T, rng, config.sensor)
    rgb, mask = shade(scene, T, rng, config)
    search = search_config(T, bounds, config, pipeline)
    grasps, labels = labelled_hands(view.cloud, obj, bounds, search, rng, config)
    circles = hand_circles(grasps, T, config.sensor, search.hand, config.opening_margin)
    s = config.sensor
    inside = (circles[:, 0] >= 0) & (circles[:, 0] < s.width) & (circles[:, 1] >= 0) & (circles[:, 1] < s.height)
    pos, neg = np.flatnonzero(inside & (labels == 1)), np.flatnonzero(inside & (labels == 0))
    return RenderedCircleScene(rgb, view.depth, circles[pos], circles[neg], T, mask, grasps[pos], grasps[neg],
                               obj, s)


# ---------------------------------------------------------------- Cornell files

def rectangle_text(circles: np.ndarray) -> str:
    """Cornell ``cpos``/``cneg`` text of circles (K, 4): rectangles with jaw ``d / 2``
    (:func:`gpd.graspcnn.circles.circles_to_rectangles`), four ``x y`` lines each, 3 decimals."""
    if len(circles) == 0:
        return ""
    corners = circles_to_rectangles(circles, jaw=np.asarray(circles)[:, 2] / 2).reshape(-1, 2)
    return "".join(f"{x:.3f} {y:.3f}\n" for x, y in corners)


def write_cornell_image(out_dir, index: int, scene: RenderedCircleScene) -> str:
    """Write ``pcdNNNNr.png``, ``pcdNNNNcpos.txt`` and ``pcdNNNNcneg.txt`` (each atomically) for
    ``scene``; returns the name ``pcdNNNN``."""
    from ..io.atomic import write_atomic
    from ..io.png import encode_png

    if not 0 <= index <= 9999:
        raise ValueError(f"Cornell image numbers have four digits, got {index}")
    name = f"pcd{index:04d}"
    base = os.path.join(os.fspath(out_dir), name)
    png = encode_png(scene.rgb)
    write_atomic(base + "cpos.txt", lambda f: f.write(rectangle_text(scene.circles)), binary=False)
    write_atomic(base + "cneg.txt", lambda f: f.write(rectangle_text(scene.negatives)), binary=False)
    write_atomic(base + "r.png", lambda f: f.write(png))
    return name


def write_cornell_dir(meshes: list[str], out_dir, rng: np.random.Generator, *, images_per_mesh: int = 4,
                      start_index: int = 1000, config: CircleRenderConfig = CircleRenderConfig(),
                      scale: float = 1.0) -> dict:
    """Render ``images_per_mesh`` scenes of every mesh file and write the ones with at least one
    positive circle to ``out_dir`` (created) as Cornell images numbered from ``start_index``.

    Each mesh draws from its own child of ``rng`` (``rng.spawn``), so a mesh's images do not
    depend on which meshes before it were skipped. Returns ``{"images": written,
    "empty": scenes without a positive (not written), "positives": total, "negatives": total,
    "skipped": [(path, reason)] meshes that could not be loaded, "per_image": [{"name", "mesh",
    "positives", "negatives"}]}``.
    """
    from ..dataset.meshes import MeshSkipped, load_mesh

    os.makedirs(os.fspath(out_dir), exist_ok=True)
    out = {"images": 0, "empty": 0, "positives": 0, "negatives": 0, "skipped": [], "per_image": []}
    for path, child in zip(meshes, rng.spawn(len(meshes))):
        try:
            mesh = load_mesh(path, scale=scale).mesh
        except MeshSkipped as e:
            out["skipped"].append((str(path), str(e)))
            continue
        for _ in range(images_per_mesh):
            scene = render_circle_scene(mesh, child, config=config)
            if len(scene.circles) == 0:
                out["empty"] += 1
                continue
            name = write_cornell_image(out_dir, start_index + out["images"], scene)
            out["images"] += 1
            out["positives"] += len(scene.circles)
            out["negatives"] += len(scene.negatives)
            out["per_image"].append({"name": name, "mesh": str(path), "positives": len(scene.circles),
                                     "negatives": len(scene.negatives)})
    return out


__all__ = ["CircleRenderConfig", "RenderedCircleScene", "camera_pose", "hand_circles", "place_on_table",
           "project", "render_circle_scene", "shade", "stable_rotation", "write_cornell_dir"]
