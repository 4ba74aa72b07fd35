"""Static obstacles in the robot's base frame: boxes, spheres and upright cylinders.

Every obstacle is an immutable value (frozen dataclass) validated at construction;
positions and sizes are in metres, in the base frame of the :class:`RobotModel`.
Three spellings are supported:

* Python: ``Box(center=(0.8, 0.0, 0.4), size=(0.6, 1.0, 0.05), name="table")``;
* the command line (:func:`parse_obstacle_spec`): ``box:CX,CY,CZ,SX,SY,SZ``,
  ``sphere:CX,CY,CZ,R``, ``cylinder:CX,CY,CZ,R,H``;
* YAML / ROS parameters (:func:`obstacle_from_dict`, :func:`obstacle_to_dict`):
  ``{"type": "box", "center": [..], "size": [..], "name": ".."}``, with ``radius`` for
  a sphere and ``radius`` and ``length`` for a cylinder.

Physical ranges (checked at construction, so a value from a message, a parameter
or the command line is refused with :class:`ObstacleSpecError` naming the field and
the value before any geometry routine sees it):

==========================================  =================================
field                                       range
==========================================  =================================
every centre coordinate                     ``|c| <= MAX_COORDINATE`` = 100 m
box edge lengths, radii, cylinder length    ``[MIN_EXTENT, MAX_EXTENT]`` = [1e-4, 100] m
==========================================  =================================

A 100 m obstacle or one centred 100 m away is already far beyond any arm's workspace;
larger values are typing or unit errors (and values around 1e160 overflow the squared
distances of the geometry kernels).

Each obstacle builds its python-fcl collision object with :meth:`fcl_object` (for
users' own checks; the planner's distances use coal, see :mod:`manip_planner.collision.arm`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping, Union

import numpy as np

from manip_planner.exceptions import ObstacleSpecError

__all__ = [
    "Box",
    "Sphere",
    "Cylinder",
    "Obstacle",
    "OBSTACLE_TYPES",
    "parse_obstacle_spec",
    "obstacle_from_dict",
    "obstacle_to_dict",
    "MAX_COORDINATE",
    "MIN_EXTENT",
    "MAX_EXTENT",
]

#: Largest absolute centre coordinate, m.
MAX_COORDINATE = 100.0
#: Smallest box edge length, radius or cylinder length, m.
MIN_EXTENT = 1e-4
#: Largest box edge length, radius or cylinder length, m.
MAX_EXTENT = 100.0


def _vec3(kind: str, field: str, value) -> np.ndarray:
    """A read-only finite float vector of length 3, or ObstacleSpecError naming ``kind.field``."""
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ObstacleSpecError(f"{kind}.{field}", value, "must be 3 numbers (m)") from None
    if arr.size != 3:
        raise ObstacleSpecError(f"{kind}.{field}", value, f"must be 3 numbers (m), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ObstacleSpecError(f"{kind}.{field}", value, "contains NaN or inf")
    arr.setflags(write=False)
    return arr


def _center(kind: str, value) -> np.ndarray:
    arr = _vec3(kind, "center", value)
    if np.any(np.abs(arr) > MAX_COORDINATE):
        raise ObstacleSpecError(
            f"{kind}.center", arr.tolist(), f"every coordinate must be within +-{MAX_COORDINATE:g} m of the base"
        )
    return arr


def _extent_range(kind: str, field: str, v: float) -> float:
    if not MIN_EXTENT <= v <= MAX_EXTENT:
        raise ObstacleSpecError(f"{kind}.{field}", v, f"must be in [{MIN_EXTENT:g}, {MAX_EXTENT:g}] m")
    return v


def _positive(kind: str, field: str, value) -> float:
    if isinstance(value, bool):
        raise ObstacleSpecError(f"{kind}.{field}", value, "must be a number (m)")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ObstacleSpecError(f"{kind}.{field}", value, "must be a number (m)") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ObstacleSpecError(f"{kind}.{field}", value, "must be finite and > 0 (m)")
    return _extent_range(kind, field, v)


def _name(kind: str, value) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ObstacleSpecError(f"{kind}.name", value, "must be a non-empty string")
    return value


def _translation(center: np.ndarray):
    import fcl  # python-fcl: only for these helpers, never on the planner's path

    return fcl.Transform(np.eye(3), np.array(center, dtype=float))


class _Shape:
    """What the three shapes share: value equality, hashing, a plain repr and an fcl object.

    Equality and hashing use the shape's kind and its dataclass fields (arrays as tuples), so
    two shapes with the same values are equal and can be used as dict keys.
    """

    def fcl_object(self):
        """A new python-fcl collision object placed at ``center`` (base frame)."""
        import fcl

        return fcl.CollisionObject(self.fcl_geometry(), _translation(self.center))

    def _key(self):
        values = (getattr(self, f.name) for f in fields(self))
        return (self.kind, *(tuple(v.tolist()) if isinstance(v, np.ndarray) else v for v in values))

    def __eq__(self, other):
        return type(other) is type(self) and self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    def __repr__(self):
        shown = (f"{f.name}={_shown(getattr(self, f.name))}" for f in fields(self))
        return f"{type(self).__name__}({', '.join(shown)})"


def _shown(value) -> str:
    return str(value.tolist()) if isinstance(value, np.ndarray) else repr(value)


@dataclass(frozen=True, eq=False, repr=False)
class Box(_Shape):
    """Axis-aligned box (edges parallel to the base-frame axes).

    Parameters
    ----------
    center : array_like
        Shape (3,): centre in the base frame, m.
    size : array_like
        Shape (3,): full edge lengths along x, y, z, m (each > 0).
    name : str
        Identifier used in distance reports.

    Raises
    ------
    ObstacleSpecError
        When a vector has the wrong length, a non-finite entry, a coordinate beyond
        ``MAX_COORDINATE`` or an edge length outside ``[MIN_EXTENT, MAX_EXTENT]``.
    """

    center: np.ndarray
    size: np.ndarray
    name: str = "box"

    kind = "box"

    def __post_init__(self):
        object.__setattr__(self, "center", _center("box", self.center))
        size = _vec3("box", "size", self.size)
        if not np.all(size > 0.0):
            raise ObstacleSpecError("box.size", size.tolist(), "every edge length must be > 0 (m)")
        if not np.all((size >= MIN_EXTENT) & (size <= MAX_EXTENT)):
            raise ObstacleSpecError(
                "box.size", size.tolist(), f"every edge length must be in [{MIN_EXTENT:g}, {MAX_EXTENT:g}] m"
            )
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "name", _name("box", self.name))

    def fcl_geometry(self):
        """A new python-fcl box centred at its own origin."""
        import fcl

        return fcl.Box(*map(float, self.size))


@dataclass(frozen=True, eq=False, repr=False)
class Sphere(_Shape):
    """Sphere.

    Parameters
    ----------
    center : array_like
        Shape (3,): centre in the base frame, m.
    radius : float
        Radius, m (> 0).
    name : str
        Identifier used in distance reports.

    Raises
    ------
    ObstacleSpecError
        On a wrong or non-finite value, or one outside the physical ranges (module docstring).
    """

    center: np.ndarray
    radius: float
    name: str = "sphere"

    kind = "sphere"

    def __post_init__(self):
        object.__setattr__(self, "center", _center("sphere", self.center))
        object.__setattr__(self, "radius", _positive("sphere", "radius", self.radius))
        object.__setattr__(self, "name", _name("sphere", self.name))

    def fcl_geometry(self):
        """A new python-fcl sphere centred at its own origin."""
        import fcl

        return fcl.Sphere(self.radius)


@dataclass(frozen=True, eq=False, repr=False)
class Cylinder(_Shape):
    """Upright cylinder: its axis is parallel to the base-frame z axis.

    Parameters
    ----------
    center : array_like
        Shape (3,): centre (mid-height point on the axis) in the base frame, m.
    radius : float
        Radius, m (> 0).
    length : float
        Full height along z, m (> 0).
    name : str
        Identifier used in distance reports.

    Raises
    ------
    ObstacleSpecError
        On a wrong or non-finite value, or one outside the physical ranges (module docstring).
    """

    center: np.ndarray
    radius: float
    length: float
    name: str = "cylinder"

    kind = "cylinder"

    def __post_init__(self):
        object.__setattr__(self, "center", _center("cylinder", self.center))
        object.__setattr__(self, "radius", _positive("cylinder", "radius", self.radius))
        object.__setattr__(self, "length", _positive("cylinder", "length", self.length))
        object.__setattr__(self, "name", _name("cylinder", self.name))

    def fcl_geometry(self):
        """A new python-fcl cylinder centred at its own origin, axis along z."""
        import fcl

        return fcl.Cylinder(self.radius, self.length)


Obstacle = Union[Box, Sphere, Cylinder]

OBSTACLE_TYPES = {"box": Box, "sphere": Sphere, "cylinder": Cylinder}

# Number of comma-separated values after "type:" in the command-line syntax.
_SPEC_COUNTS = {"box": 6, "sphere": 4, "cylinder": 5}
_SPEC_SYNTAX = "box:CX,CY,CZ,SX,SY,SZ | sphere:CX,CY,CZ,R | cylinder:CX,CY,CZ,R,H (m)"


def parse_obstacle_spec(spec: str, name: str = None) -> Obstacle:
    """Parse the command-line obstacle syntax.

    Parameters
    ----------
    spec : str
        ``box:CX,CY,CZ,SX,SY,SZ`` (centre and full edge lengths), ``sphere:CX,CY,CZ,R``
        or ``cylinder:CX,CY,CZ,R,H`` (centre, radius, full height along z); all in m,
        base frame. Whitespace around tokens is ignored; the type is case-insensitive.
    name : str, optional
        Obstacle name; default the type (``"box"``, ...).

    Returns
    -------
    Box, Sphere or Cylinder

    Raises
    ------
    ObstacleSpecError
        On an unknown type, a wrong number of values, a non-number or an invalid size.
    """
    if not isinstance(spec, str) or ":" not in spec:
        raise ObstacleSpecError("obstacle", spec, f"expected {_SPEC_SYNTAX}")
    kind, _, rest = spec.partition(":")
    kind = kind.strip().lower()
    if kind not in _SPEC_COUNTS:
        raise ObstacleSpecError("obstacle", spec, f"unknown obstacle type {kind!r}; expected {_SPEC_SYNTAX}")
    tokens = [t.strip() for t in rest.split(",")]
    if len(tokens) != _SPEC_COUNTS[kind]:
        raise ObstacleSpecError(
            "obstacle",
            spec,
            f"{kind} takes {_SPEC_COUNTS[kind]} comma-separated values, got {len(tokens)}; expected {_SPEC_SYNTAX}",
        )
    values = []
    for token in tokens:
        try:
            values.append(float(token))
        except ValueError:
            raise ObstacleSpecError("obstacle", spec, f"{token!r} is not a number") from None
    name = kind if name is None else name
    if kind == "box":
        return Box(center=values[:3], size=values[3:], name=name)
    if kind == "sphere":
        return Sphere(center=values[:3], radius=values[3], name=name)
    return Cylinder(center=values[:3], radius=values[3], length=values[4], name=name)


_DICT_FIELDS = {"box": ("center", "size"), "sphere": ("center", "radius"), "cylinder": ("center", "radius", "length")}


def obstacle_from_dict(d: Mapping[str, Any]) -> Obstacle:
    """Build an obstacle from its YAML / ROS-parameter mapping.

    Parameters
    ----------
    d : mapping
        ``type`` (``box``, ``sphere`` or ``cylinder``), ``center`` (3 numbers, m) and
        ``size`` (box, 3 full edge lengths, m), ``radius`` (sphere, cylinder, m),
        ``length`` (cylinder, full height along z, m); ``name`` optional (default the type).

    Returns
    -------
    Box, Sphere or Cylinder

    Raises
    ------
    ObstacleSpecError
        On a missing or unknown key, an unknown type or an invalid value.
    """
    if not isinstance(d, Mapping):
        raise ObstacleSpecError("obstacle", d, "must be a mapping with a 'type' key")
    kind = d.get("type")
    if not isinstance(kind, str) or kind.strip().lower() not in _DICT_FIELDS:
        raise ObstacleSpecError("obstacle.type", kind, f"must be one of {sorted(_DICT_FIELDS)}")
    kind = kind.strip().lower()
    required = _DICT_FIELDS[kind]
    allowed = set(required) | {"type", "name"}
    unknown = sorted(str(k) for k in d if k not in allowed)
    if unknown:
        raise ObstacleSpecError(f"{kind}", unknown, f"unknown keys; a {kind} takes {sorted(allowed)}")
    missing = [k for k in required if k not in d]
    if missing:
        raise ObstacleSpecError(f"{kind}.{missing[0]}", None, f"missing; a {kind} needs {list(required)}")
    kwargs = {k: d[k] for k in required}
    if "name" in d:
        kwargs["name"] = d["name"]
    return OBSTACLE_TYPES[kind](**kwargs)


def obstacle_to_dict(obstacle: Obstacle) -> dict:
    """The YAML / ROS-parameter mapping of an obstacle (inverse of :func:`obstacle_from_dict`).

    Returns
    -------
    dict
        Plain Python types only (lists of float, float, str).

    Raises
    ------
    ObstacleSpecError
        When ``obstacle`` is not a Box, Sphere or Cylinder.
    """
    if isinstance(obstacle, Box):
        return {
            "type": "box",
            "center": obstacle.center.tolist(),
            "size": obstacle.size.tolist(),
            "name": obstacle.name,
        }
    if isinstance(obstacle, Sphere):
        return {"type": "sphere", "center": obstacle.center.tolist(), "radius": obstacle.radius, "name": obstacle.name}
    if isinstance(obstacle, Cylinder):
        return {
            "type": "cylinder",
            "center": obstacle.center.tolist(),
            "radius": obstacle.radius,
            "length": obstacle.length,
            "name": obstacle.name,
        }
    raise ObstacleSpecError("obstacle", obstacle, "not a Box, Sphere or Cylinder")
