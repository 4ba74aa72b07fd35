r"""Capsules that contain each link's collision meshes, for arms without a fitted table (METHOD.md section 28).

:data:`~manip_planner.collision.capsules.ROBOT_LINK_CAPSULES` holds the smallest capsules of
the UR10's and the Panda's meshes, fitted offline (minutes per arm). Every other arm got
heuristic capsules (0.05 m around the joint segment) that do not contain its meshes. Here a
capsule is fitted in milliseconds per link and cached per robot:

1. The link's collision vertices in the link frame: mesh vertices; a box's corners; the
   corners of the box around a cylinder or sphere (:func:`link_vertices`). Only the vertices
   of their convex hull matter (a capsule is convex): the hull of the vertices contains every
   triangle, so a capsule containing the hull vertices contains the mesh.
2. :func:`fit_capsule`: for each candidate axis (the three principal axes of the hull
   vertices, and the link frame's axes) and axis line (through the vertices' centroid or the
   centre of their bounding rectangle across the axis), the radius/length trade-off is a 1-D
   search: for a radius r on a grid above the largest distance ρ from the line, the shortest
   segment is ``[max(z - sqrt(r² - ρ²)), min(z + sqrt(r² - ρ²))]`` (z along the axis), and the
   capsule of least volume is kept; a short pattern search then tilts and shifts the line.
3. The radius of the chosen segment is recomputed as the largest distance of any hull vertex
   from it (+1e-6 m): containment holds by construction, whatever the search found.

:func:`load_or_fit_capsules` reads the fitted table from the user cache
(:mod:`manip_planner.io.cache_files`), keyed by the URDF text, the contents of its collision
mesh files and this module's source, and fits and writes it otherwise. The table is handed to
the core as ``derive_link_capsules(robot, fitted=table)``. When the meshes cannot be loaded
it returns None (the caller keeps the heuristic and warns once).
"""

from __future__ import annotations

import hashlib
import math
import os
import xml.etree.ElementTree as ET
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from manip_planner.exceptions import RobotModelError
from manip_planner.io.cache_files import cache_directory, cache_disabled, log_debug, read_entry, write_entry
from manip_planner.kinematics.robot_model import RobotModel

__all__ = [
    "fit_capsule",
    "link_vertices",
    "fit_mesh_capsules",
    "load_or_fit_capsules",
    "mesh_capsules_key",
    "default_fitted_capsules",
]

#: Format version of the cache files.
FORMAT = 1
#: Added to every fitted radius, m (floating-point safety; containment is exact before it).
RADIUS_PAD = 1e-6
_RADII = 48  # radius grid of the 1-D search

Capsule = Tuple[Tuple[float, float, float], Tuple[float, float, float], float]


# ---------------------------------------------------------------------------- vertices
def _corners(half: np.ndarray) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    return signs * half


def _shape_vertices(shape) -> Optional[np.ndarray]:
    """Points whose convex hull contains ``shape`` (its own frame), or None for an unknown shape."""
    if hasattr(shape, "vertices"):
        return np.array(shape.vertices(), dtype=float).reshape(-1, 3)
    if hasattr(shape, "halfSide"):
        return _corners(np.array(shape.halfSide, dtype=float))
    if hasattr(shape, "radius") and hasattr(shape, "halfLength"):  # cylinder (capsule: + r along z)
        r, hl = float(shape.radius), float(shape.halfLength)
        if type(shape).__name__ == "Capsule":
            hl += r
        return _corners(np.array([r, r, hl]))
    if hasattr(shape, "radius"):
        r = float(shape.radius)
        return _corners(np.array([r, r, r]))
    return None


def link_vertices(robot: RobotModel, geometry_model) -> Dict[str, np.ndarray]:
    """Collision vertices of every link in its own frame: ``link -> (K, 3)`` (m).

    Parameters
    ----------
    robot : RobotModel
    geometry_model : pinocchio.GeometryModel
        The robot's collision geometry (e.g. :func:`manip_planner.io.collision_meshes.load_collision_meshes`).

    Raises
    ------
    RobotModelError
        When a geometry has a shape whose extent is unknown (it would not be contained).
    """
    model = robot.pin_model
    parts: Dict[str, List[np.ndarray]] = {}
    for g in geometry_model.geometryObjects:
        V = _shape_vertices(g.geometry)
        if V is None:
            raise RobotModelError("collision", g.name, f"shape {type(g.geometry).__name__} has no known extent")
        frame = model.frames[g.parentFrame]
        lMg = frame.placement.actInv(g.placement)  # geometry placement is relative to the joint
        parts.setdefault(frame.name, []).append(V @ lMg.rotation.T + lMg.translation)
    return {link: np.vstack(Vs) for link, Vs in parts.items()}


# ---------------------------------------------------------------------------- fitting
def _hull_points(P: np.ndarray) -> np.ndarray:
    """The vertices of the convex hull of ``P`` (all of ``P`` when it is flat or tiny)."""
    if len(P) < 5:
        return P
    try:
        from scipy.spatial import ConvexHull

        return P[ConvexHull(P).vertices]
    except Exception:  # flat or degenerate point set (qhull error): every point
        return P


def _best_for_lines(P: np.ndarray, axes: np.ndarray, centres: np.ndarray):
    """Least-volume capsule of ``P`` for each line (axis u_i through c_i), by the radius search.

    Returns (volume (L,), t0 (L,), t1 (L,), r (L,)).
    """
    D = P[None, :, :] - centres[:, None, :]  # (L, K, 3)
    z = np.einsum("lkj,lj->lk", D, axes)
    rho2 = np.maximum(np.einsum("lkj,lkj->lk", D, D) - z * z, 0.0)
    r_min = np.sqrt(rho2.max(axis=1))  # (L,)
    span = z.max(axis=1) - z.min(axis=1)
    grid = np.linspace(0.0, 1.0, _RADII)
    r = r_min[:, None] + grid[None, :] * np.maximum(0.5 * span, 1e-4)[:, None]  # (L, R)
    s = np.sqrt(np.maximum(r[:, :, None] ** 2 - rho2[:, None, :], 0.0))  # (L, R, K)
    t1 = np.max(z[:, None, :] - s, axis=2)
    t0 = np.min(z[:, None, :] + s, axis=2)
    length = np.maximum(t1 - t0, 0.0)
    vol = math.pi * r * r * length + 4.0 / 3.0 * math.pi * r**3
    k = np.argmin(vol, axis=1)
    rows = np.arange(len(axes))
    return vol[rows, k], t0[rows, k], t1[rows, k], r[rows, k]


def _frame(u: np.ndarray):
    e1 = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


def _segment_distance(P: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    denom = float(ab @ ab)
    t = np.zeros(len(P)) if denom == 0.0 else np.clip((P - a) @ ab / denom, 0.0, 1.0)
    return np.linalg.norm(P - (a + t[:, None] * ab), axis=1)


def fit_capsule(points: np.ndarray, iterations: int = 30) -> Capsule:
    """A small capsule containing ``points`` (rule in the module docstring).

    Parameters
    ----------
    points : np.ndarray
        Shape (K, 3), m; K >= 1.
    iterations : int
        Pattern-search steps after the initial axes.

    Returns
    -------
    (p0, p1, radius)
        Segment end points and radius, m; every point is within ``radius`` of ``[p0, p1]``.
    """
    P = _hull_points(np.asarray(points, dtype=float).reshape(-1, 3))
    c0 = P.mean(axis=0)
    vt = np.linalg.svd(P - c0, full_matrices=False)[2] if len(P) > 1 else np.eye(3)
    axes = [a / np.linalg.norm(a) for a in list(vt) + list(np.eye(3))]
    lines_u, lines_c = [], []
    for u in axes:
        e1, e2 = _frame(u)
        X = np.stack([(P - c0) @ e1, (P - c0) @ e2], axis=1)
        mid = 0.5 * (X.max(axis=0) + X.min(axis=0))
        for c in (c0, c0 + mid[0] * e1 + mid[1] * e2):
            lines_u.append(u)
            lines_c.append(c)
    U, C = np.array(lines_u), np.array(lines_c)
    vol, t0, t1, r = _best_for_lines(P, U, C)
    i = int(np.argmin(vol))
    best = (float(vol[i]), U[i], C[i])
    extent = float(np.max(np.linalg.norm(P - c0, axis=1))) or 1e-3
    step_shift, step_tilt = 0.1 * extent, 0.1
    for _ in range(iterations):
        _, u, c = best
        e1, e2 = _frame(u)
        cand_u, cand_c = [], []
        for e in (e1, e2, -e1, -e2):
            tilted = u + step_tilt * e
            cand_u.append(tilted / np.linalg.norm(tilted))
            cand_c.append(c)
            cand_u.append(u)
            cand_c.append(c + step_shift * e)
        v, *_ = _best_for_lines(P, np.array(cand_u), np.array(cand_c))
        j = int(np.argmin(v))
        if v[j] < best[0]:
            best = (float(v[j]), cand_u[j], cand_c[j])
        else:
            step_shift *= 0.5
            step_tilt *= 0.5
    _, u, c = best
    _, t0, t1, _ = _best_for_lines(P, u[None], c[None])
    a, b = c + float(t0[0]) * u, c + float(t1[0]) * u
    if float(t1[0]) < float(t0[0]):
        a = b = 0.5 * (a + b)
    radius = float(_segment_distance(P, a, b).max()) + RADIUS_PAD  # containment by construction
    return tuple(a.tolist()), tuple(b.tolist()), radius


def fit_mesh_capsules(robot: RobotModel, geometry_model) -> Dict[str, Tuple[Capsule, ...]]:
    """``link -> ((p0, p1, radius),)``: one capsule containing each link's collision geometry."""
    return {link: (fit_capsule(V),) for link, V in link_vertices(robot, geometry_model).items()}


# ---------------------------------------------------------------------------- cache
def _mesh_files(urdf_path: str, urdf_xml: str, package_dirs: Sequence[str]) -> List[Optional[str]]:
    """Resolved paths of the URDF's collision mesh files (None for one not found)."""
    try:
        root = ET.fromstring(urdf_xml)
    except ET.ParseError:
        return []
    out = []
    for mesh in root.iter("mesh"):
        name = mesh.get("filename") or ""
        found = None
        if name.startswith("package://"):
            rest = name[len("package://") :]
            for d in package_dirs:
                if os.path.isfile(os.path.join(d, rest)):
                    found = os.path.join(d, rest)
                    break
        else:
            path = name[len("file://") :] if name.startswith("file://") else name
            path = path if os.path.isabs(path) else os.path.join(os.path.dirname(urdf_path), path)
            found = path if os.path.isfile(path) else None
        out.append(found)
    return out


def mesh_capsules_key(robot: RobotModel, package_dirs: Sequence[str]) -> str:
    """Hex digest of the URDF text, its mesh files' contents and this module's source."""
    digest = hashlib.sha256()
    digest.update((robot.urdf_xml or "").encode("utf-8"))
    for path in _mesh_files(robot.urdf_path or "", robot.urdf_xml or "", package_dirs):
        if path is None:
            digest.update(b"missing")
            continue
        with open(path, "rb") as fh:
            digest.update(hashlib.sha256(fh.read()).digest())
    try:
        with open(__file__, "rb") as fh:
            digest.update(fh.read())
    except OSError:
        digest.update(__name__.encode("utf-8"))
    digest.update(str(FORMAT).encode())
    return digest.hexdigest()


def _parse(entry: dict, robot: RobotModel):
    try:
        table = {
            str(link): tuple((tuple(map(float, p0)), tuple(map(float, p1)), float(r)) for p0, p1, r in caps)
            for link, caps in entry["capsules"].items()
        }
    except (ValueError, TypeError, KeyError, AttributeError):
        return None
    names = {f.name for f in robot.pin_model.frames}
    return table if all(link in names for link in table) else None


def load_or_fit_capsules(
    robot: RobotModel, package_dirs: Optional[Sequence[str]] = None, directory: Optional[os.PathLike] = None
) -> Optional[Dict[str, Tuple[Capsule, ...]]]:
    """The fitted capsule table of ``robot`` (cached per robot), or None when its meshes cannot be loaded.

    Parameters
    ----------
    robot : RobotModel
        Loaded from a URDF file (``urdf_path``); otherwise None is returned.
    package_dirs : sequence of str, optional
        Where ``package://`` URIs resolve (default: example-robot-data's share folder).
    directory : path, optional
        Cache directory (default :func:`~manip_planner.io.cache_files.cache_directory`).

    Returns
    -------
    dict or None
        ``link -> ((p0, p1, radius), ...)`` (link frame, m), for
        ``derive_link_capsules(robot, fitted=...)``.
    """
    from manip_planner.io.collision_meshes import default_package_dirs, load_collision_meshes

    path = getattr(robot, "urdf_path", None)
    if not path or not os.path.isfile(path) or robot.urdf_xml is None:
        return None
    dirs = list(package_dirs) if package_dirs is not None else default_package_dirs()
    use_cache = not cache_disabled()
    if use_cache:
        try:
            key = mesh_capsules_key(robot, dirs)
        except OSError as exc:
            log_debug(__name__, "mesh files unreadable (%s)", exc)
            return None
        folder = os.fspath(directory) if directory is not None else cache_directory()
        cache_path = os.path.join(folder, f"mesh_capsules-{key}.json")
        import pathlib

        cache_path = pathlib.Path(cache_path)
        entry = read_entry(cache_path, key, FORMAT)
        if entry is not None:
            table = _parse(entry, robot)
            if table is not None:
                return table
    try:
        geometry = load_collision_meshes(robot, dirs)
        table = fit_mesh_capsules(robot, geometry)
    except RobotModelError as exc:
        log_debug(__name__, "collision meshes not loaded (%s)", exc)
        return None
    if use_cache:
        entry = {
            "format": FORMAT,
            "key": key,
            "capsules": {link: [[list(p0), list(p1), r] for p0, p1, r in caps] for link, caps in table.items()},
        }
        write_entry(cache_path, entry)
    return table


def default_fitted_capsules(robot: RobotModel) -> Tuple[Optional[Dict[str, Tuple[Capsule, ...]]], Optional[str]]:
    """The ``fitted`` table for ``derive_link_capsules`` of an arm without a shipped table, and a warning.

    Returns ``(None, None)`` when the shipped tables cover every collision link (UR10, Panda:
    nothing is read), ``(table, None)`` when the meshes were fitted (or read from the cache),
    ``(None, warning)`` when they cannot be loaded (the heuristic capsules stay).
    """
    from manip_planner.collision.capsules import links_without_table

    if not links_without_table(robot, include_fixed=False):
        return None, None
    table = load_or_fit_capsules(robot)
    if table is None:
        return None, (
            "collision meshes not loaded: the collision capsules are the 0.05 m heuristic, which need not "
            "contain the links (obstacle and self clearances are not conservative); give link_capsules"
        )
    return table, None
