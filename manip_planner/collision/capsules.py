r"""Collision shapes of the arm: one capsule (or sphere) per link, derived from the URDF.

The arm is checked against obstacles only (not against itself), through swept-sphere
shapes that make signed distances and their gradients cheap and smooth. A
:class:`LinkCapsule` is the set of points within ``radius`` of the segment
``[p0, p1]``, given in its link's frame; it is a sphere when ``p0 == p1``.

Derivation rule (:func:`derive_link_capsules`)
----------------------------------------------
For every link moved by a planned joint (a BODY frame of the model whose parent joint
is not the universe; with ``include_fixed=True`` also the links fixed to the base, for
self-collision) that has ``<collision>`` elements in the URDF:

0. If the URDF's ``<robot name>`` has a fitted table (:data:`ROBOT_LINK_CAPSULES`:
   ``ur10`` and ``panda`` of example-robot-data) and the link's ``<collision>`` elements
   are the ones the table was fitted to (same geometry, mesh file names and origins,
   compared through a digest), the link gets the table's capsules: the smallest capsule
   containing its collision meshes and primitives, or two or three capsules each
   containing a slab of the mesh cut across its principal axis when that saves a quarter
   of the volume (the elbow housing, tube and wrist housing of a forearm), +2 mm, fitted
   by :func:`manip_planner.cli.mesh_check.fit_link_capsules`. A capsule is convex and
   contains every vertex of its slab (triangles clipped at the cuts), so the capsules
   contain the meshes themselves: a configuration whose capsules are apart has its
   collision meshes apart (the planner's capsules are conservative).

0b. Else, if the caller passes ``fitted`` capsules for the link (fitted to this robot's own
   collision meshes and primitives at the edge, :mod:`manip_planner.io.mesh_capsules`:
   one capsule containing every vertex of their convex hull), the link gets those.

Otherwise:

1. Each primitive ``<collision>`` geometry gives the capsule bounding it, placed by the
   element's ``<origin>``:

   * ``<sphere radius="r">``: the sphere itself;
   * ``<cylinder radius="r" length="l">`` (axis along its local z): segment
     ``z in [-l/2, l/2]``, radius ``r``;
   * ``<box size="a b c">``: segment along the longest edge, spanning that edge, with
     the radius of the half-diagonal of the other two edges.

2. If the link has any other geometry (meshes), it gets the segment from its frame
   origin to the origin of the next joint on the chain (for links of the last planned
   joint: to the tool frame origin; for links fixed to the base: to the farthest child
   link also fixed to the base), inflated by the link's radius. A zero-length
   segment gives a sphere at the link origin. This rule does not bound the meshes in
   general (measured on the UR10: vertices up to 0.115 m outside), hence the tables.

3. A capsule that lies entirely inside another capsule on the same rigid body (same
   parent joint) is dropped: it can never be closer to an obstacle than its container.

Links without ``<collision>`` elements (e.g. ``tool0``) get no shape; links fixed to
the robot's base get none either unless ``include_fixed`` (the base cannot move away
from an obstacle). When the model carries no URDF text, rule 2 is applied to each
planned joint's child link.

Mesh-link radii
---------------
``radius`` may be a float (every mesh link), a mapping ``link -> radius`` or ``None``:
the fitted tables, else per-robot defaults keyed by the URDF's ``<robot name>``
(:data:`ROBOT_LINK_RADII`), else :data:`DEFAULT_RADIUS`. A radius given explicitly
for a link replaces the fitted one (the fitted segment is kept).

Fitted capsules of the UR10 (link frame, m; :data:`ROBOT_LINK_CAPSULES` has the end points):

==================  ========  =====================================================
link                radii     what they cover
==================  ========  =====================================================
``base_link``       0.083     the base disc
``shoulder_link``   0.108     the shoulder housing
``upper_arm_link``  0.113, 0.084  shoulder-lift housing; tube and elbow end
``forearm_link``    0.087, 0.047, 0.073  elbow housing; tube; wrist-1 housing
``wrist_1_link``    0.068     wrist-1/2 housing
``wrist_2_link``    0.067     wrist-2/3 housing
``wrist_3_link``    0.048     flange (a sphere)
==================  ========  =====================================================

Overrides
---------
``overrides`` maps a link name to ``{"p0": [..], "p1": [..], "radius": r}`` (any
subset; missing entries keep the derived values, a new link needs all three) or to
``{"disabled": True}``, which removes the link's shapes.

No file is read here: the URDF text comes from ``robot.urdf_xml``.
"""

from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Dict, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import pinocchio as pin

from manip_planner.exceptions import InvalidInputError, RobotModelError, UnknownFrameError
from manip_planner.kinematics.robot_model import RobotModel

__all__ = [
    "LinkCapsule",
    "derive_link_capsules",
    "links_without_table",
    "DEFAULT_RADIUS",
    "ROBOT_LINK_RADII",
    "ROBOT_LINK_CAPSULES",
]

#: Radius (m) of mesh links of robots without a per-link table.
DEFAULT_RADIUS = 0.05

#: Per-robot mesh-link radii (m), keyed by the URDF ``<robot name>`` and the link name.
ROBOT_LINK_RADII: Dict[str, Dict[str, float]] = {
    "ur10": {
        "shoulder_link": 0.080,
        "upper_arm_link": 0.075,
        "forearm_link": 0.060,
        "wrist_1_link": 0.050,
        "wrist_2_link": 0.050,
        "wrist_3_link": 0.050,
    },
}

#: Fitted capsules (rule 0), keyed by URDF ``<robot name>`` and link: (digest of the link's
#: ``<collision>`` elements, ((p0, p1 in the link frame (m), radius (m)), ...)). Generated by
#: ``python -m manip_planner.cli.mesh_check fit ur10`` (and ``panda``).
ROBOT_LINK_CAPSULES: Dict[str, Dict[str, tuple]] = {
    "ur10": {
        "base_link": ("25a383faed29", (((0.0, -0.024, 0.0081), (-0.0, 0.024, 0.008), 0.083),)),
        "shoulder_link": ("7f1dbb5ad338", (((0.0013, 0.0122, 0.0009), (-0.0037, 0.0036, -0.0189), 0.108),)),
        "upper_arm_link": (
            "03cce7c82387",
            (
                ((-0.0002, -0.0548, 0.0035), (0.0007, -0.0505, 0.0145), 0.113),
                ((0.0014, -0.0454, 0.1609), (0.0006, -0.0469, 0.6131), 0.084),
            ),
        ),
        "forearm_link": (
            "129636666e44",
            (
                ((0.0, 0.0056, 0.0008), (0.0005, 0.0052, 0.0187), 0.087),
                ((0.0001, -0.0005, 0.5091), (-0.0003, -0.0008, 0.0938), 0.047),
                ((-0.001, 0.0034, 0.5602), (-0.0002, 0.0061, 0.5733), 0.073),
            ),
        ),
        "wrist_1_link": ("f3465add04a2", (((0.0003, 0.1077, -0.0013), (-0.0009, 0.1138, 0.0154), 0.068),)),
        "wrist_2_link": ("63996d16b447", (((-0.0, 0.015, 0.115), (0.0001, -0.0015, 0.109), 0.067),)),
        "wrist_3_link": ("da3d0cef2e91", (((-0.0, 0.0701, 0.001), (0.0, 0.0701, 0.001), 0.048),)),
        "ee_link": ("9e75805cba6b", (((-0.0118, 0.0, -0.0), (-0.0082, 0.0, 0.0), 0.01),)),
    },
    "panda": {
        "panda_link0": ("caac4dcab38b", (((-0.0017, -0.0001, 0.0509), (-0.0574, 0.0001, 0.0239), 0.108),)),
        "panda_link1": ("58bca71d6eae", (((0.0, -0.0536, 0.0019), (0.0, -0.0002, -0.1399), 0.078),)),
        "panda_link2": ("2f3489206e43", (((-0.0001, -0.1418, 0.0), (-0.0001, 0.0015, 0.0535), 0.078),)),
        "panda_link3": ("a43cf481451f", (((0.001, -0.0001, -0.0808), (0.0837, 0.0428, 0.0012), 0.071),)),
        "panda_link4": ("35dfab2b27d1", (((-0.0824, 0.0813, 0.0), (-0.0006, -0.0001, 0.0419), 0.072),)),
        "panda_link5": ("484bbac219dd", (((0.0036, 0.0631, 0.0003), (0.0066, 0.0106, -0.2419), 0.072),)),
        "panda_link6": ("244171c4bf4c", (((0.0236, 0.006, 0.0061), (0.0868, 0.0086, -0.0006), 0.077),)),
        "panda_link7": ("671fda3b7b0c", (((-0.0051, -0.0052, 0.073), (0.0326, 0.0328, 0.0822), 0.051),)),
        "panda_hand": ("46492773367c", (((-0.0001, -0.0759, 0.0212), (-0.0002, 0.06, 0.0314), 0.051),)),
        "panda_leftfinger": ("c9746f3c9fdb", (((-0.0, 0.014, 0.0063), (0.0, 0.011, 0.0449), 0.019),)),
        "panda_rightfinger": ("df7a44f8e727", (((0.0, -0.014, 0.0063), (-0.0, -0.011, 0.0449), 0.019),)),
    },
}

_OVERRIDE_KEYS = {"p0", "p1", "radius", "disabled"}


def _finite_point(field: str, value) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(field, value, "must be 3 numbers (m)") from None
    if arr.size != 3 or not np.all(np.isfinite(arr)):
        raise InvalidInputError(field, value, "must be 3 finite numbers (m)")
    arr.setflags(write=False)
    return arr


def _positive_radius(field: str, value) -> float:
    if isinstance(value, bool):
        raise InvalidInputError(field, value, "must be a number (m)")
    try:
        r = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(field, value, "must be a number (m)") from None
    if not math.isfinite(r) or r <= 0.0:
        raise InvalidInputError(field, value, "must be finite and > 0 (m)")
    return r


@dataclass(frozen=True, eq=False)
class LinkCapsule:
    """A capsule rigidly attached to a link: the points within ``radius`` of ``[p0, p1]``.

    Attributes
    ----------
    link : str
        Name of the link (a BODY frame of the robot model).
    frame_id : int
        Pinocchio frame id of ``link``.
    p0, p1 : np.ndarray
        Shape (3,): segment end points in the link frame, m (read-only). A sphere when equal.
    radius : float
        Radius, m (> 0).

    Raises
    ------
    InvalidInputError
        On a non-finite point, a wrong length or a radius <= 0.
    """

    link: str
    frame_id: int
    p0: np.ndarray
    p1: np.ndarray
    radius: float

    def __post_init__(self):
        if not isinstance(self.link, str) or not self.link:
            raise InvalidInputError("link", self.link, "must be a non-empty string")
        if isinstance(self.frame_id, bool) or not isinstance(self.frame_id, (int, np.integer)) or self.frame_id < 0:
            raise InvalidInputError("frame_id", self.frame_id, "must be a frame index >= 0")
        object.__setattr__(self, "frame_id", int(self.frame_id))
        object.__setattr__(self, "p0", _finite_point(f"{self.link}.p0", self.p0))
        object.__setattr__(self, "p1", _finite_point(f"{self.link}.p1", self.p1))
        object.__setattr__(self, "radius", _positive_radius(f"{self.link}.radius", self.radius))

    @property
    def length(self) -> float:
        """Segment length ``|p1 - p0|``, m (0 for a sphere)."""
        return float(np.linalg.norm(self.p1 - self.p0))

    @property
    def is_sphere(self) -> bool:
        """True when the segment is degenerate (``p0 == p1``)."""
        return self.length == 0.0

    def _key(self):
        return (self.link, self.frame_id, tuple(self.p0.tolist()), tuple(self.p1.tolist()), self.radius)

    def __eq__(self, other):
        return isinstance(other, LinkCapsule) and self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    def __repr__(self):
        return (
            f"LinkCapsule(link={self.link!r}, frame_id={self.frame_id}, p0={self.p0.tolist()}, "
            f"p1={self.p1.tolist()}, radius={self.radius})"
        )


# ---------------------------------------------------------------------------- URDF parsing
def _floats(text: Optional[str], count: int, field: str, default=None):
    if text is None:
        if default is None:
            raise RobotModelError(field, None, "missing attribute in the URDF")
        return list(default)
    try:
        values = [float(t) for t in text.split()]
    except ValueError:
        raise RobotModelError(field, text, "not a list of numbers in the URDF") from None
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise RobotModelError(field, text, f"expected {count} finite numbers in the URDF")
    return values


def _origin(elem: ET.Element, field: str) -> pin.SE3:
    """Placement of a URDF ``<origin xyz rpy>`` child of ``elem`` (identity when absent)."""
    origin = elem.find("origin")
    if origin is None:
        return pin.SE3.Identity()
    xyz = _floats(origin.get("xyz"), 3, f"{field}.origin.xyz", default=(0.0, 0.0, 0.0))
    rpy = _floats(origin.get("rpy"), 3, f"{field}.origin.rpy", default=(0.0, 0.0, 0.0))
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.array(xyz))


def _primitive_segment(geometry: ET.Element, field: str):
    """(p0, p1, radius) of the capsule bounding a primitive, in the geometry frame; None for meshes."""
    sphere = geometry.find("sphere")
    if sphere is not None:
        r = _floats(sphere.get("radius"), 1, f"{field}.sphere.radius")[0]
        return np.zeros(3), np.zeros(3), r
    cylinder = geometry.find("cylinder")
    if cylinder is not None:
        r = _floats(cylinder.get("radius"), 1, f"{field}.cylinder.radius")[0]
        length = _floats(cylinder.get("length"), 1, f"{field}.cylinder.length")[0]
        half = np.array([0.0, 0.0, 0.5 * length])
        return -half, half, r
    box = geometry.find("box")
    if box is not None:
        size = np.array(_floats(box.get("size"), 3, f"{field}.box.size"))
        axis = int(np.argmax(size))
        others = [size[k] for k in range(3) if k != axis]
        half = np.zeros(3)
        half[axis] = 0.5 * size[axis]
        return -half, half, 0.5 * math.hypot(*others)
    return None


def _urdf_collisions(urdf_xml: str, with_tree: bool = False):
    """The URDF's robot name and a map link name -> [(origin SE3, geometry element), ...].

    With ``with_tree``, also the link tree: a map parent link -> [child links].
    """
    try:
        root = ET.fromstring(urdf_xml)
    except ET.ParseError as exc:
        raise RobotModelError("urdf", urdf_xml[:80], f"cannot be parsed: {exc}") from None
    out = {}
    for link in root.iter("link"):
        name = link.get("name")
        items = []
        for k, col in enumerate(link.findall("collision")):
            geometry = col.find("geometry")
            if geometry is not None:
                items.append((_origin(col, f"{name}.collision[{k}]"), geometry))
        if items:
            out[name] = items
    if not with_tree:
        return root.get("name", ""), out
    tree: Dict[str, list] = {}
    for joint in root.findall("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is not None and child is not None:
            tree.setdefault(parent.get("link"), []).append(child.get("link"))
    return root.get("name", ""), out, tree


def collision_digest(items) -> str:
    """Digest of a link's ``<collision>`` elements (geometry, mesh file name, origin): identifies
    the geometry a fitted capsule was made for."""
    parts = []
    for lMg, geometry in items:
        if geometry is None:
            parts.append("none")
            continue
        for child in geometry:
            attrs = dict(child.attrib)
            if "filename" in attrs:
                attrs["filename"] = attrs["filename"].replace("\\", "/").rsplit("/", 1)[-1]
            parts.append(child.tag + repr(sorted(attrs.items())))
        parts.append(repr(np.round(lMg.homogeneous, 9).tolist()))
    return hashlib.sha1(";".join(parts).encode()).hexdigest()[:12]


# ---------------------------------------------------------------------------- derivation
def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom == 0.0 else min(1.0, max(0.0, float((p - a) @ ab) / denom))
    return float(np.linalg.norm(p - (a + t * ab)))


def _next_point(model: pin.Model, robot: RobotModel, frame: pin.Frame, children: Mapping[str, list]) -> np.ndarray:
    """Origin of the next joint on the chain (or of the tool frame) in ``frame``'s coordinates.

    For a link fixed to the base (``include_fixed``: e.g. the torso or the locked other arm
    of a bigger robot) the next planned joint is not its own: the point is the origin of its
    farthest child link (``children``: the URDF's link tree, parent -> child links) that is
    also fixed to the base, or its own origin (a sphere).
    """
    joint = frame.parentJoint
    if joint == 0:
        best = np.zeros(3)
        for name in children.get(frame.name, ()):
            if not model.existFrame(name, pin.FrameType.BODY):
                continue
            child = model.frames[model.getFrameId(name, pin.FrameType.BODY)]
            if child.parentJoint != 0:
                continue
            p = frame.placement.actInv(child.placement.translation)
            if float(p @ p) > float(best @ best):
                best = p
        return best
    if joint + 1 < model.njoints:
        jMnext = model.jointPlacements[joint + 1]
    else:
        jMnext = model.frames[robot.tool_frame_id].placement
    return frame.placement.actInv(jMnext.translation)


def _mesh_radius(radius, robot_name: str, link: str) -> float:
    if isinstance(radius, Mapping):
        if link in radius:
            return _positive_radius(f"radius[{link!r}]", radius[link])
        return ROBOT_LINK_RADII.get(robot_name, {}).get(link, DEFAULT_RADIUS)
    if radius is None:
        return ROBOT_LINK_RADII.get(robot_name, {}).get(link, DEFAULT_RADIUS)
    return _positive_radius("radius", radius)


def _contained(inner: LinkCapsule, outer: LinkCapsule, outer_in_inner_frame: Tuple[np.ndarray, np.ndarray]) -> bool:
    a, b = outer_in_inner_frame
    slack = outer.radius - inner.radius
    if slack < 0.0:
        return False
    tol = 1e-12
    return (
        _point_segment_distance(inner.p0, a, b) <= slack + tol
        and _point_segment_distance(inner.p1, a, b) <= slack + tol
    )


def _drop_contained(model: pin.Model, capsules: list) -> list:
    """Remove capsules lying inside another capsule on the same joint (same rigid body).

    Of two identical capsules the first is kept.
    """

    def inside(c: LinkCapsule, o: LinkCapsule) -> bool:
        fc, fo = model.frames[c.frame_id], model.frames[o.frame_id]
        if fc.parentJoint != fo.parentJoint:
            return False
        cMo = fc.placement.actInv(fo.placement)
        return _contained(c, o, (cMo.act(np.array(o.p0)), cMo.act(np.array(o.p1))))

    keep = []
    for i, c in enumerate(capsules):
        dropped = any(k != i and inside(c, o) and (k < i or not inside(o, c)) for k, o in enumerate(capsules))
        if not dropped:
            keep.append(c)
    return keep


def derive_link_capsules(
    robot: RobotModel,
    radius: Union[None, float, Mapping[str, float]] = None,
    overrides: Optional[Mapping[str, Mapping]] = None,
    include_fixed: bool = False,
    fitted: Optional[Mapping[str, Sequence[tuple]]] = None,
) -> Tuple[LinkCapsule, ...]:
    """Collision capsules of the links moved by the planned joints (rule in the module docstring).

    Parameters
    ----------
    robot : RobotModel
        The arm; its ``urdf_xml`` supplies the ``<collision>`` geometry.
    radius : float or mapping or None
        Radius (m) of mesh links: one value for all, a mapping ``link -> radius``, or
        ``None`` for the per-robot defaults (:data:`ROBOT_LINK_RADII`, else
        :data:`DEFAULT_RADIUS`).
    overrides : mapping, optional
        ``link -> {"p0": (3,), "p1": (3,), "radius": float}`` (link frame, m; a subset
        keeps the derived rest) or ``link -> {"disabled": True}``.
    include_fixed : bool
        Also give shapes to links fixed to the base (for self-collision); they are
        first in the result.
    fitted : mapping, optional
        ``link -> ((p0, p1, radius), ...)`` (link frame, m): capsules containing the link's
        collision geometry, fitted by the caller to this robot's meshes (rule 0b; e.g.
        :func:`manip_planner.io.mesh_capsules.load_or_fit_capsules`). Used for links
        without a matching shipped table; ignored for links that are not moving bodies.

    Returns
    -------
    tuple of LinkCapsule
        Ordered from base to tool (by parent joint, then frame id).

    Raises
    ------
    UnknownFrameError
        When an override names a link that is not a moving body of the model.
    InvalidInputError
        On an invalid radius or override entry.
    RobotModelError
        When the URDF text cannot be parsed.
    """
    model = robot.pin_model
    body_frames = {}
    for fid, frame in enumerate(model.frames):
        if frame.type == pin.FrameType.BODY and (frame.parentJoint != 0 or include_fixed):
            body_frames.setdefault(frame.name, fid)

    children: Dict[str, list] = {}
    if robot.urdf_xml is not None:
        robot_name, collisions, children = _urdf_collisions(robot.urdf_xml, with_tree=True)
    else:
        robot_name = ""
        collisions = {}
        for name, fid in body_frames.items():
            frame = model.frames[fid]
            if frame.placement.isIdentity() and model.frames[frame.parentFrame].type == pin.FrameType.JOINT:
                collisions[name] = [(pin.SE3.Identity(), None)]

    derived: Dict[str, list] = {}
    for name, fid in body_frames.items():
        if name not in collisions:
            continue
        frame = model.frames[fid]
        table = ROBOT_LINK_CAPSULES.get(robot_name, {}).get(name)
        table = table[1] if table is not None and table[0] == collision_digest(collisions[name]) else None
        if table is None and fitted is not None:
            table = fitted.get(name)
        if table:
            explicit = (
                isinstance(radius, Mapping) and name in radius or not (radius is None or isinstance(radius, Mapping))
            )
            derived[name] = [
                LinkCapsule(name, fid, p0, p1, _mesh_radius(radius, robot_name, name) if explicit else r)
                for p0, p1, r in table
            ]
            continue
        caps = []
        has_mesh = False
        for k, (lMg, geometry) in enumerate(collisions[name]):
            seg = None if geometry is None else _primitive_segment(geometry, f"{name}.collision[{k}]")
            if seg is None:
                has_mesh = True
                continue
            p0, p1, r = seg
            caps.append(LinkCapsule(name, fid, lMg.act(p0), lMg.act(p1), r))
        if has_mesh:
            p1 = _next_point(model, robot, frame, children)
            caps.append(LinkCapsule(name, fid, np.zeros(3), p1, _mesh_radius(radius, robot_name, name)))
        derived[name] = caps
    if isinstance(radius, Mapping):
        for link in radius:
            if link not in body_frames:
                raise UnknownFrameError("radius", link, f"not a moving link; links: {sorted(body_frames)}")

    for link, spec in dict(overrides or {}).items():
        if link not in body_frames:
            raise UnknownFrameError("overrides", link, f"not a moving link; links: {sorted(body_frames)}")
        if not isinstance(spec, Mapping):
            raise InvalidInputError(f"overrides[{link!r}]", spec, "must be a mapping")
        unknown = sorted(set(spec) - _OVERRIDE_KEYS)
        if unknown:
            raise InvalidInputError(f"overrides[{link!r}]", unknown, f"unknown keys; allowed {sorted(_OVERRIDE_KEYS)}")
        if spec.get("disabled", False):
            derived[link] = []
            continue
        fid = body_frames[link]
        current = derived.get(link, [])
        if not ({"p0", "p1", "radius"} & set(spec)):
            continue
        if "p0" in spec or "p1" in spec or not current:
            missing = [k for k in ("p0", "p1", "radius") if k not in spec]
            base = current[-1] if current else None
            if base is None and missing:
                raise InvalidInputError(
                    f"overrides[{link!r}]",
                    dict(spec),
                    f"the link has no derived shape; give p0, p1 and radius (missing {missing})",
                )
            p0 = spec.get("p0", base.p0 if base is not None else None)
            p1 = spec.get("p1", base.p1 if base is not None else None)
            r = spec.get("radius", base.radius if base is not None else None)
            derived[link] = [
                LinkCapsule(
                    link,
                    fid,
                    _finite_point(f"overrides[{link!r}].p0", p0),
                    _finite_point(f"overrides[{link!r}].p1", p1),
                    _positive_radius(f"overrides[{link!r}].radius", r),
                )
            ]
        else:
            r = _positive_radius(f"overrides[{link!r}].radius", spec["radius"])
            derived[link] = [LinkCapsule(c.link, c.frame_id, c.p0, c.p1, r) for c in current]

    capsules = [c for caps in derived.values() for c in caps]
    capsules = _drop_contained(model, capsules)
    capsules.sort(key=lambda c: (model.frames[c.frame_id].parentJoint, c.frame_id))
    return tuple(capsules)


def links_without_table(robot: RobotModel, include_fixed: bool = True) -> Tuple[str, ...]:
    """The links with ``<collision>`` geometry that no shipped fitted table (rule 0) covers.

    Empty for the example-robot-data UR10 and Panda; every collision link of other arms.
    """
    if robot.urdf_xml is None:
        return ()
    robot_name, collisions = _urdf_collisions(robot.urdf_xml)
    model = robot.pin_model
    table = ROBOT_LINK_CAPSULES.get(robot_name, {})
    out = []
    for name, items in collisions.items():
        if not model.existFrame(name, pin.FrameType.BODY):
            continue
        if not include_fixed and model.frames[model.getFrameId(name, pin.FrameType.BODY)].parentJoint == 0:
            continue
        entry = table.get(name)
        if entry is None or entry[0] != collision_digest(items):
            out.append(name)
    return tuple(out)
