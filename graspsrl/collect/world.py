"""The scene around the robot: bin, workspace, camera, object split and object spawning.

World frame: ``z`` up, metres. The table is the plane ``z = 0``; the UR5's base stands on a
30 cm pedestal at the origin; the bin is centred at ``BIN_CENTER`` in front of it with its
floor's top face at ``FLOOR_Z``. Heights "above the bin floor" are ``z - FLOOR_Z``.

The action's ``(x, y, z, yaw)`` in [-1, 1] map linearly onto :data:`WORKSPACE`: ``x, y`` over
the bin's inside less 3 cm (±19 cm), ``z`` = tool-point (fingertip) height above the floor from
3.5 cm ("table level") to 30 cm (the start height), yaw over [-π/2, π/2] (a parallel gripper is
symmetric under a half turn).

Calibration of π_scripted's success (300-episode runs on the paper preset, train objects, seed
0): with the fingertips allowed down to 1.5 cm and a 40 N rubber-padded gripper (friction 1.0)
it lifted its target in ~35–40 % of episodes (60–80-episode probes), far above the paper's ~15 %.
Raising table level and weakening the gripper bring it down: 24.7 % (3 cm, 10 N, pads 0.5),
20.3 % (3 cm, 8 N, 0.4), 22.3 % (3.5 cm, 10 N, 0.5), 29.7 % (4 cm, 10 N, 0.5), 16.3 % (3.5 cm,
8 N, 0.4: the default). Neighbouring settings differ by a few points, about as much as the
run-to-run spread of this chaotic pile, so the defaults are "in the paper's range", not a
fitted optimum.

Re-checked after the world was made faster (10 solver iterations instead of pybullet's 50,
EGL rendering; same 1/240 s substep, motion, contacts and geometry), 300 episodes each with
``graspsrl rollout --policy scripted --episodes 300 --preset paper --seed 0``: 22.0 %
[17.7, 27.0] on train objects and 22.0 % [17.7, 27.0] on test objects (Wilson 95 %).
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data

from graspsrl.collect.quiet import quiet_c_output as quiet_c_output  # env.py: world.quiet_c_output
from graspsrl.errors import ConfigError

ASSETS = Path(__file__).parent / "assets"
BIN_URDF = "bin.urdf"

BIN_CENTER = (0.48, 0.0)
"""Centre of the bin's floor in the world (x, y) [m]."""
BIN_INNER = 0.44
"""Inside width and depth of the bin [m]."""
BIN_WALL_HEIGHT = 0.07
"""Height of the bin's walls above its floor [m]."""
BIN_WALL_THICKNESS = 0.02
FLOOR_THICKNESS = 0.01
FLOOR_Z = FLOOR_THICKNESS
"""World height of the bin floor's top face [m]."""

NUM_RANDOM_URDFS = 1000


@dataclass(frozen=True)
class Workspace:
    """The box the action's (x, y, z, yaw) ∈ [-1, 1]⁴ maps onto (world m, height above floor)."""

    center: tuple[float, float] = BIN_CENTER
    half_extent: float = BIN_INNER / 2 - 0.03
    z_low: float = 0.035
    z_high: float = 0.30
    yaw_range: float = math.pi / 2

    def to_world(self, action: np.ndarray) -> tuple[np.ndarray, float]:
        """``action[:4]`` in [-1, 1] → tool-point position (3,) [m, world] and yaw [rad]."""
        a = np.clip(np.asarray(action[:4], dtype=np.float64), -1.0, 1.0)
        x = self.center[0] + a[0] * self.half_extent
        y = self.center[1] + a[1] * self.half_extent
        height = self.z_low + (a[2] + 1.0) / 2.0 * (self.z_high - self.z_low)
        return np.array([x, y, FLOOR_Z + height]), float(a[3] * self.yaw_range)

    def to_action(self, position: np.ndarray, yaw: float) -> np.ndarray:
        """Inverse of :meth:`to_world` (not clipped): world position (3,) + yaw → (4,) float64."""
        x = (position[0] - self.center[0]) / self.half_extent
        y = (position[1] - self.center[1]) / self.half_extent
        height = position[2] - FLOOR_Z
        z = 2.0 * (height - self.z_low) / (self.z_high - self.z_low) - 1.0
        return np.array([x, y, z, yaw / self.yaw_range])


WORKSPACE = Workspace()
"""The v1 world's workspace (table level 3.5 cm); a world's own is :func:`workspace`."""


def workspace(table_level: float) -> Workspace:
    """The workspace of a world whose fingertips reach down to ``table_level`` [m] above the
    floor (``WorldConfig.table_level``); x, y, the start height and the yaw are the same in
    every world."""
    return Workspace(z_low=float(table_level))


def bin_urdf() -> str:
    """URDF text of the bin: a floor slab and four walls, one static body."""
    cx, cy = BIN_CENTER
    half = BIN_INNER / 2
    t, h = BIN_WALL_THICKNESS, BIN_WALL_HEIGHT
    outer = BIN_INNER + 2 * t
    boxes = [((cx, cy, FLOOR_THICKNESS / 2), (outer, outer, FLOOR_THICKNESS))]
    wall_z = FLOOR_Z + h / 2
    boxes += [
        ((cx + half + t / 2, cy, wall_z), (t, outer, h)),
        ((cx - half - t / 2, cy, wall_z), (t, outer, h)),
        ((cx, cy + half + t / 2, wall_z), (BIN_INNER, t, h)),
        ((cx, cy - half - t / 2, wall_z), (BIN_INNER, t, h)),
    ]
    shapes = ""
    for (x, y, z), (sx, sy, sz) in boxes:
        origin = f'<origin xyz="{x:.6g} {y:.6g} {z:.6g}" rpy="0 0 0"/>'
        geometry = f'<geometry><box size="{sx:.6g} {sy:.6g} {sz:.6g}"/></geometry>'
        shapes += (
            f'    <visual>{origin}{geometry}<material name="bin"><color rgba="0.55 0.42 0.3 1"/>'
            f"</material></visual>\n    <collision>{origin}{geometry}</collision>\n"
        )
    return (
        '<?xml version="1.0"?>\n<!-- generated by graspsrl.collect.world.bin_urdf -->\n'
        '<robot name="bin">\n  <link name="bin">\n'
        '    <contact><lateral_friction value="0.8"/></contact>\n'
        '    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>\n'
        + shapes
        + "  </link>\n</robot>\n"
    )


def inside_bin(position: tuple[float, float, float] | np.ndarray) -> bool:
    """Whether a point lies over the bin's inside, above its floor (objects that left: False)."""
    dx = abs(position[0] - BIN_CENTER[0])
    dy = abs(position[1] - BIN_CENTER[1])
    half = BIN_INNER / 2 + 0.005
    return dx <= half and dy <= half and FLOOR_Z - 0.02 <= position[2] <= FLOOR_Z + 0.6


def wall_distance(x: float, y: float) -> float:
    """Distance [m] from the point ``(x, y)`` [m, world] to the nearest inner wall of the bin
    (negative: outside it)."""
    half = BIN_INNER / 2
    return float(half - max(abs(x - BIN_CENTER[0]), abs(y - BIN_CENTER[1])))


def wall_normal(x: float, y: float) -> np.ndarray:
    """The unit normal (2,) of the inner wall nearest ``(x, y)`` [m, world]: along x or y."""
    dx, dy = abs(x - BIN_CENTER[0]), abs(y - BIN_CENTER[1])
    return np.array([1.0, 0.0]) if dx >= dy else np.array([0.0, 1.0])


def close_angle(yaw: float, normal: np.ndarray) -> float:
    """Degrees [0, 90] between the direction a wrist at ``yaw`` [rad] opens the fingers along
    (the pads' closing direction, the tool's y axis) and a wall's ``normal`` (2,): 0 opens
    towards the wall, 90 along it."""
    opening = np.array([-np.sin(yaw), np.cos(yaw)])
    return float(np.degrees(np.arccos(min(1.0, abs(float(opening @ normal))))))


# --- camera ---------------------------------------------------------------------------------

CAMERA_EYE = (0.98, 0.0, 0.80)
"""Camera position [m, world]: across the bin from the robot, looking down at both."""
CAMERA_TARGET = (0.40, 0.0, 0.11)
CAMERA_FOV_DEG = 52.0
CAMERA_NEAR = 0.05
CAMERA_FAR = 3.0


def camera_spec(width: int, height: int) -> dict[str, object]:
    """Intrinsics and extrinsics of the fixed camera, as pybullet matrices (column-major (16,))."""
    view = p.computeViewMatrix(CAMERA_EYE, CAMERA_TARGET, (0.0, 0.0, 1.0))
    projection = p.computeProjectionMatrixFOV(
        CAMERA_FOV_DEG, width / height, CAMERA_NEAR, CAMERA_FAR
    )
    return {
        "width": width,
        "height": height,
        "fov_deg": CAMERA_FOV_DEG,
        "near": CAMERA_NEAR,
        "far": CAMERA_FAR,
        "eye": list(CAMERA_EYE),
        "target": list(CAMERA_TARGET),
        "view_matrix": [float(v) for v in view],
        "projection_matrix": [float(v) for v in projection],
    }


def load_egl(client: int) -> None:
    """Load the eglRenderer plugin into ``client``; ConfigError if this machine lacks it.

    On Mesa's software EGL (llvmpipe), rendering stays in the calling thread
    (``LP_NUM_THREADS=0`` unless already set): one robot process, one core. Measured on 2 busy
    cores, llvmpipe's own threads made a 360² render slower (~56 ms wall) than none (~38 ms).
    """
    import pkgutil

    os.environ.setdefault("LP_NUM_THREADS", "0")
    loader = pkgutil.get_loader("eglRenderer")
    filename = getattr(loader, "get_filename", lambda: None)() if loader else None
    plugin = -1
    if filename:
        with quiet_c_output():
            plugin = p.loadPlugin(filename, "_eglRendererPlugin", physicsClientId=client)
    if plugin < 0:
        raise ConfigError(
            "renderer 'egl' is not available here (eglRenderer plugin did not load); "
            "use renderer: tiny (a --config file with 'renderer: tiny')"
        )


def render(client: int, camera: dict[str, object], renderer: str) -> tuple[np.ndarray, np.ndarray]:
    """One render: rgb (H,W,3) uint8 and mask (H,W) int16 (body id per pixel, -1 background)."""
    width, height = int(camera["width"]), int(camera["height"])  # type: ignore[call-overload]
    quiet = quiet_c_output() if renderer == "egl" else contextlib.nullcontext()
    with quiet:  # the EGL plugin prints its vendor on its first renders
        _, _, rgba, _, seg = p.getCameraImage(
            width,
            height,
            viewMatrix=camera["view_matrix"],
            projectionMatrix=camera["projection_matrix"],
            renderer=p.ER_TINY_RENDERER if renderer == "tiny" else p.ER_BULLET_HARDWARE_OPENGL,
            physicsClientId=client,
        )
    rgb = np.ascontiguousarray(np.reshape(rgba, (height, width, 4))[:, :, :3], dtype=np.uint8)
    mask = np.reshape(seg, (height, width)).astype(np.int16)
    return rgb, mask


# --- objects --------------------------------------------------------------------------------


def object_urdf(name: str) -> str:
    """Absolute path of a split name such as ``random_urdfs/123/123.urdf``."""
    return str(Path(pybullet_data.getDataPath()) / name)


COLLISIONS = ("mesh", "hull")
"""How objects collide (``WorldConfig.object_collision``): ``mesh``, as shipped (pybullet makes
a convex shape of every vertex of the ``.obj``, ~200, most of them inside), or ``hull``: the same
convex shape from its hull's vertices only (~65), so a contact query costs a third as much."""
HULLS_FILE = "object_hulls.json"
_HULLS: dict[str, list[int]] | None = None


def object_hulls() -> dict[str, list[int]]:
    """``{"ddd": [vertex indices]}``: the convex hull's vertices of each shipped ``random_urdfs``
    mesh, as 0-based indices of its ``.obj``'s ``v`` lines, from the committed table
    ``assets/object_hulls.json`` (``write_hulls`` makes it with scipy's Qhull). A mesh without
    finite vertices (``random_urdfs/168``) has no entry."""
    global _HULLS
    if _HULLS is None:
        import json

        _HULLS = json.loads((ASSETS / HULLS_FILE).read_text())["hulls"]
    return _HULLS


def _obj_vertices(path: Path) -> np.ndarray:
    """The ``v`` lines of a Wavefront ``.obj`` file: (V,3) float64, in the file's order."""
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


def write_hulls(directory: Path = ASSETS) -> Path:
    """(Re)compute the hull table from the meshes shipped with pybullet; returns its path.
    Needs scipy (the ``stats`` extra); reading the table does not."""
    import json

    from scipy.spatial import ConvexHull

    hulls: dict[str, list[int]] = {}
    for i in range(NUM_RANDOM_URDFS):
        v = _obj_vertices(Path(pybullet_data.getDataPath()) / f"random_urdfs/{i:03d}/{i:03d}.obj")
        if len(v) >= 4 and np.isfinite(v).all():
            hulls[f"{i:03d}"] = sorted(int(k) for k in ConvexHull(v).vertices)
    path = directory / HULLS_FILE
    body = {"source": "pybullet_data random_urdfs .obj, scipy.spatial.ConvexHull", "hulls": hulls}
    path.write_text(json.dumps(body, separators=(",", ":")))
    return path


def hull_urdf(name: str) -> str:
    """A URDF of ``random_urdfs/ddd/ddd.urdf`` that collides as its mesh's convex hull
    vertices only (``object_collision: hull``) and looks as shipped (the visual mesh is the
    shipped ``.obj``): generated once into the temp dir, named by its content's hash, written
    atomically. A shape without a hull entry returns the shipped URDF."""
    files = _hull_files(name)
    if files is None:
        return object_urdf(name)
    (hull_obj, obj_text), (path, urdf_text) = files
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        for target, text in ((hull_obj, obj_text), (path, urdf_text)):
            tmp = target.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(text)
            os.replace(tmp, target)
    return str(path)


@functools.cache
def _hull_files(name: str) -> tuple[tuple[Path, str], tuple[Path, str]] | None:
    """``((obj path, text), (urdf path, text))`` of :func:`hull_urdf`'s files for ``name``
    (computed once per process: a refill of 55 objects does not rebuild them), or None for a
    shape without a hull entry."""
    import hashlib
    import tempfile

    stem = Path(name).stem
    index = object_hulls().get(stem)
    if index is None:
        return None
    shipped = Path(object_urdf(name))
    obj = shipped.with_suffix(".obj")
    v = _obj_vertices(obj)[index]
    # A fan of faces references every hull vertex: pybullet's convex shape uses the vertices only.
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v]
    lines += [f"f 1 {k} {k + 1}" for k in range(2, len(v))]
    obj_text = "\n".join(lines) + "\n"
    head, sep, tail = shipped.read_text().partition("<collision>")
    head = head.replace(f'filename="{stem}.obj"', f'filename="{obj}"')
    digest = hashlib.sha256((obj_text + head + tail).encode()).hexdigest()[:16]
    folder = Path(tempfile.gettempdir()) / "graspsrl-hulls"
    hull_obj = folder / f"{stem}-{digest}.obj"
    tail = tail.replace(f'filename="{stem}.obj"', f'filename="{hull_obj}"')
    return (hull_obj, obj_text), (folder / f"{stem}-{digest}.urdf", head + sep + tail)


def object_path(name: str, collision: str = "mesh") -> str:
    """The URDF to load for split name ``name`` with ``collision`` (:data:`COLLISIONS`)."""
    if collision not in COLLISIONS:
        raise ConfigError(
            f"object_collision must be one of {', '.join(COLLISIONS)}, got {collision!r}"
        )
    return hull_urdf(name) if collision == "hull" else object_urdf(name)


def object_split(
    seed: int,
    num_train: int = 200,
    num_test: int = 100,
    *,
    selection: str = "all",
    scale: float = 1.0,
    stroke: float = 0.085,
) -> dict[str, list[str]]:
    """Deterministic split of pybullet's 1000 ``random_urdfs``: a seeded permutation, cut in two.

    Returns ``{"train": [num_train names], "test": [num_test names]}``, names relative to
    ``pybullet_data`` (``random_urdfs/ddd/ddd.urdf``), disjoint. ``selection="fits"`` first
    keeps only the shapes that fit ``stroke`` at ``scale`` with ≥ 1 cm a side
    (:func:`fits_stroke`), ``"elongated"`` only those that fit so at some yaws but not at
    every yaw (:func:`elongated`), in the same seeded order; ``"all"`` keeps the permutation of v1.
    """
    order = np.random.default_rng(seed).permutation(NUM_RANDOM_URDFS)
    if selection in ("fits", "elongated"):
        keep = fits_stroke if selection == "fits" else elongated
        shapes = object_shapes()
        order = np.array([i for i in order if keep(shapes[int(i)], scale, stroke)])
        if len(order) < num_train + num_test:
            raise ConfigError(
                f"object_selection {selection} keeps {len(order)} shapes at scale {scale} and "
                f"stroke {stroke} m, fewer than the {num_train} + {num_test} the split needs"
            )
    names = [f"random_urdfs/{i:03d}/{i:03d}.urdf" for i in order]
    return {"train": names[:num_train], "test": names[num_train : num_train + num_test]}


SHAPES_FILE = "object_shapes.json"
FIT_CLEARANCE = 0.01
"""Clearance a side [m] that ``object_selection: fits`` asks of a shape inside the stroke."""


def fits_stroke(shape: dict[str, object], scale: float, stroke: float) -> bool:
    """Whether a shape lying flat fits between the open pads with :data:`FIT_CLEARANCE` a side."""
    return float(shape["narrow"]) * scale + 2 * FIT_CLEARANCE <= stroke  # type: ignore[arg-type]


def elongated(shape: dict[str, object], scale: float, stroke: float) -> bool:
    """Whether a shape lying flat fits the stroke across its narrow axis (:func:`fits_stroke`)
    but not across its widest: its widest horizontal width at ``scale`` exceeds ``stroke``."""
    wide = float(shape["wide"]) * scale  # type: ignore[arg-type]
    return fits_stroke(shape, scale, stroke) and wide > stroke


def shape_of_mesh(vertices: np.ndarray) -> dict[str, object]:
    """Dimensions of a mesh lying on its thinnest principal axis: vertices (N,3) [m] ->
    ``thickness``, ``narrow`` (narrowest width over yaw), ``wide`` (widest) [m], and
    ``flat`` (x, y, z, w), the orientation that lays it so (its thinnest axis up)."""
    v = np.asarray(vertices, dtype=np.float64)
    centred = v - v.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov(centred.T))  # ascending variance: column 0 is thinnest
    rot = np.stack([vecs[:, 2], vecs[:, 1], vecs[:, 0]])  # rows: new x, y, z axes in body frame
    if np.linalg.det(rot) < 0:
        rot[1] = -rot[1]
    flat = centred @ rot.T  # (N, 3) in the flat frame
    angles = np.linspace(0.0, np.pi, 90, endpoint=False)
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (90, 2)
    proj = flat[:, :2] @ directions.T  # (N, 90)
    widths = proj.max(axis=0) - proj.min(axis=0)
    # rot maps body -> flat; the body's orientation in the world is rot (as a rotation matrix)
    quat = _quaternion_from_matrix(rot)
    return {
        "thickness": float(np.ptp(flat[:, 2])),
        "narrow": float(widths.min()),
        "wide": float(widths.max()),
        "flat": [float(q) for q in quat],
    }


def _quaternion_from_matrix(m: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a proper rotation matrix (3,3)."""
    w = math.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return (x / n, y / n, z / n, w / n)


def _mesh_vertices(client: int, index: int) -> np.ndarray:
    """Collision-mesh vertices (N,3) [m, scale 1, body frame] of ``random_urdfs/index`` as
    pybullet builds its shape (``getMeshData``)."""
    body = p.loadURDF(
        object_urdf(f"random_urdfs/{index:03d}/{index:03d}.urdf"), physicsClientId=client
    )
    vertices = body_vertices(client, body)
    p.removeBody(body, physicsClientId=client)
    return vertices


def body_vertices(client: int, body: int) -> np.ndarray:
    """Collision-mesh vertices (N,3) [m] of a one-link body in its base frame (``getMeshData``,
    scaled as loaded); a shape whose mesh gives no finite vertex (``random_urdfs/168``) is
    described by the 8 corners of its axis-aligned box instead."""
    _, vertices = p.getMeshData(body, -1, physicsClientId=client)
    raw = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    v: np.ndarray = raw[np.isfinite(raw).all(axis=1)]
    if len(v) >= 4:
        return v
    lo, hi = (np.asarray(c) for c in p.getAABB(body, -1, physicsClientId=client))
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    rot = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    return (corners - np.asarray(pos)) @ rot  # world box corners back into the body frame


_SHAPES: list[dict[str, object]] | None = None


def object_shapes() -> list[dict[str, object]]:
    """The 1000 ``random_urdfs`` shapes' dimensions at scale 1 (:func:`shape_of_mesh`), from the
    committed table ``assets/object_shapes.json`` (``write_shapes`` makes it from the meshes)."""
    global _SHAPES
    if _SHAPES is None:
        import json

        _SHAPES = json.loads((ASSETS / SHAPES_FILE).read_text())["shapes"]
    return _SHAPES


def write_shapes(directory: Path = ASSETS) -> Path:
    """(Re)compute the shapes table from the meshes shipped with pybullet; returns its path."""
    import json

    client = p.connect(p.DIRECT)
    try:
        shapes = [shape_of_mesh(_mesh_vertices(client, i)) for i in range(NUM_RANDOM_URDFS)]
    finally:
        p.disconnect(client)
    path = directory / SHAPES_FILE
    body = {
        "source": "pybullet_data random_urdfs, getMeshData of the collision shape",
        "shapes": shapes,
    }
    path.write_text(json.dumps(body, separators=(",", ":")))
    return path


DROP_BATCH = 5
"""Objects released together when the bin is filled; batches fall one after another."""
DROP_SUBSTEPS = 40
"""Substeps between batches (1/240 s each)."""
SETTLE_SUBSTEPS = 120
"""Substeps after the last batch so the pile comes to rest."""


def spawn_objects(
    client: int,
    names: list[str],
    rng: np.random.Generator,
    scale: float = 1.0,
    drop_mode: str = "tumbled",
    margin: float = 0.06,
    collision: str = "mesh",
) -> list[int]:
    """Drop ``names`` into the bin in batches at random poses; returns the body ids that stayed in.

    ``scale`` is pybullet's ``globalScaling`` of each URDF (``WorldConfig.object_scale``);
    ``drop_mode`` ``tumbled`` draws a uniformly random orientation, ``settled`` lays each object
    on its thinnest principal axis at a random yaw; ``margin`` [m] keeps the drop points that
    far from the walls (``WorldConfig.drop_margin``); ``collision`` is how they collide
    (:data:`COLLISIONS`, ``WorldConfig.object_collision``). Objects that bounce out are removed
    again.
    """
    ids: list[int] = []
    half = drop_half_extent(margin)
    for start in range(0, len(names), DROP_BATCH):
        batch = names[start : start + DROP_BATCH]
        for k, name in enumerate(batch):
            x = BIN_CENTER[0] + rng.uniform(-half, half)
            y = BIN_CENTER[1] + rng.uniform(-half, half)
            z = FLOOR_Z + 0.15 + 0.07 * k
            if drop_mode == "settled":
                quat = _settled_quaternion(name, rng)
            else:
                quat = _random_quaternion(rng)
            ids.append(
                p.loadURDF(
                    object_path(name, collision),
                    (x, y, z),
                    quat,
                    globalScaling=scale,
                    physicsClientId=client,
                )
            )
        for _ in range(DROP_SUBSTEPS):
            p.stepSimulation(physicsClientId=client)
    for _ in range(SETTLE_SUBSTEPS):
        p.stepSimulation(physicsClientId=client)
    return discard_outside(client, ids)


def drop_half_extent(margin: float) -> float:
    """Half-side [m] of the square, centred on the bin, that objects are dropped over."""
    return BIN_INNER / 2 - margin


def discard_outside(client: int, ids: list[int]) -> list[int]:
    """Remove the bodies among ``ids`` that are no longer in the bin; return those that are."""
    kept = []
    for body in ids:
        pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=client)
        if inside_bin(pos):
            kept.append(body)
        else:
            p.removeBody(body, physicsClientId=client)
    return kept


def _settled_quaternion(name: str, rng: np.random.Generator) -> tuple[float, float, float, float]:
    """A flat orientation of ``random_urdfs/ddd``: thinnest axis up, turned by a random yaw."""
    index = int(Path(name).stem)
    flat = object_shapes()[index]["flat"]
    yaw = float(rng.uniform(-math.pi, math.pi))
    turn = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    _, quat = p.multiplyTransforms((0, 0, 0), turn, (0, 0, 0), flat)  # type: ignore[arg-type]
    return (float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3]))


def _random_quaternion(rng: np.random.Generator) -> tuple[float, float, float, float]:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def write_assets(directory: Path = ASSETS) -> Path:
    """(Re)write the bin URDF under ``directory``; returns its path."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / BIN_URDF
    path.write_text(bin_urdf())
    return path


# The mask drawn over the image: one implementation, the dataset viewer's.
from graspsrl.datasets.sheet import overlay_mask  # noqa: E402, F401
