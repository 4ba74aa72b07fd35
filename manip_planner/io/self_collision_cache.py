"""The checked self-collision pairs kept across processes in the user's cache directory.

Choosing which capsule pairs a planner checks for self-collision
(:func:`~manip_planner.collision.self_collision.self_collision_pairs`) classifies every
candidate pair over ``PAIR_SAMPLES`` seeded random configurations: tens of milliseconds at
each :class:`~manip_planner.planner.Planner` construction, the same every time for the same
robot, shapes and SRDF. :func:`load_or_select_pairs` reads the selection from
``$XDG_CACHE_HOME/manip_planner`` (:mod:`manip_planner.io.cache_files`), one small JSON file
per :func:`pairs_key`, and the caller passes it to the planner
(``Planner(..., self_collision_pairs=pairs)``): the core does no file I/O.

The key covers what the selection depends on: the robot's kinematic key
(:func:`~manip_planner.kinematics.manipulability.lambda_max_key`: URDF hash, frames, joints,
joint placements and position limits), the shapes of
:func:`~manip_planner.collision.self_collision.self_collision_shapes` (link, frame, its
placement and parent joint, segment and radius), the SRDF text, ``PAIR_SAMPLES`` and the
source of the modules that make the selection (a changed rule or kernel selects again).
A missing, unreadable, corrupted or mismatching file is never an error: the pairs are
selected (exactly as without a cache) and the file rewritten. ``MANIP_PLANNER_NO_CACHE=1``
turns the file cache off.
"""

from __future__ import annotations

import hashlib
import os
import pathlib
from typing import Optional, Sequence, Tuple

import numpy as np

from manip_planner.collision import capsule_batch, self_collision
from manip_planner.collision.capsules import LinkCapsule
from manip_planner.collision.self_collision import PAIR_SAMPLES, self_collision_pairs, self_collision_shapes
from manip_planner.io.cache_files import cache_directory, cache_disabled, log_debug, read_entry, write_entry
from manip_planner.kinematics.manipulability import lambda_max_key
from manip_planner.kinematics.robot_model import RobotModel

__all__ = ["load_or_select_pairs", "pairs_key", "pairs_cache_path"]

#: Format version of the cache files.
FORMAT = 1
_SOURCE_HASH: Optional[str] = None


def _source_hash() -> str:
    """Hash of the source files of the selection (its rules and its distance kernel)."""
    global _SOURCE_HASH
    if _SOURCE_HASH is None:
        digest = hashlib.sha256()
        for module in (self_collision, capsule_batch):
            try:
                with open(module.__file__, "rb") as fh:
                    digest.update(fh.read())
            except (OSError, TypeError):  # no source file (e.g. a zipped install): the module name only
                digest.update(module.__name__.encode("utf-8"))
        _SOURCE_HASH = digest.hexdigest()
    return _SOURCE_HASH


def pairs_key(robot: RobotModel, shapes: Sequence[LinkCapsule], srdf_xml: Optional[str] = None) -> str:
    """A hex digest identifying the pair selection of ``robot`` with ``shapes`` and ``srdf_xml``."""
    model = robot.pin_model
    numbers = []
    links = []
    for c in shapes:
        frame = model.frames[c.frame_id]
        links.append((c.link, int(c.frame_id), int(frame.parentJoint)))
        numbers += [np.asarray(frame.placement.homogeneous).ravel(), c.p0, c.p1, [c.radius]]
    fingerprint = hashlib.sha256(np.round(np.concatenate(numbers), 12).tobytes()).hexdigest() if numbers else ""
    srdf_hash = hashlib.sha256(srdf_xml.encode("utf-8")).hexdigest() if isinstance(srdf_xml, str) else None
    parts = repr((lambda_max_key(robot, "full"), tuple(links), fingerprint, srdf_hash, PAIR_SAMPLES, _source_hash()))
    return hashlib.sha256(parts.encode("utf-8")).hexdigest()


def pairs_cache_path(key: str, directory: Optional[os.PathLike] = None) -> pathlib.Path:
    """The cache file of the pair selection with key ``key``."""
    folder = pathlib.Path(directory) if directory is not None else cache_directory()
    return folder / f"self_collision_pairs-{key}.json"


def _read(path: pathlib.Path, key: str, shapes: Tuple[LinkCapsule, ...]):
    """The pairs of a valid cache file, else None."""
    entry = read_entry(path, key, FORMAT)
    if entry is None:
        return None
    try:
        links = [str(v) for v in entry["links"]]
        pairs = tuple((int(i), int(j)) for i, j in entry["pairs"])
    except (ValueError, TypeError, KeyError) as exc:
        log_debug(__name__, "self-collision pair cache %s unreadable (%s): selecting again", path, exc)
        return None
    C = len(shapes)
    if links != [c.link for c in shapes] or not all(0 <= i < j < C for i, j in pairs):
        log_debug(__name__, "self-collision pair cache %s does not match these shapes: selecting again", path)
        return None
    return pairs


def load_or_select_pairs(
    robot: RobotModel,
    capsules: Optional[Sequence[LinkCapsule]] = None,
    srdf_xml: Optional[str] = None,
    directory: Optional[os.PathLike] = None,
    fitted=None,
) -> Tuple[Tuple[int, int], ...]:
    """The self-collision pairs a :class:`~manip_planner.planner.Planner` with these arguments checks.

    Parameters
    ----------
    robot : RobotModel
    capsules : sequence of LinkCapsule, optional
        The planner's ``capsules`` (default derived from the URDF).
    srdf_xml : str, optional
        The planner's SRDF text.
    directory : path, optional
        Cache directory (default :func:`~manip_planner.io.cache_files.cache_directory`).
    fitted : mapping, optional
        The planner's ``fitted_capsules``.

    Returns
    -------
    tuple of (int, int)
        Indices into ``self_collision_shapes(robot, capsules, fitted)``, exactly
        ``self_collision_pairs(robot, self_collision_shapes(robot, capsules, fitted), srdf_xml)``:
        pass them as ``Planner(..., self_collision_pairs=...)``.

    Raises
    ------
    InvalidInputError
        As :func:`~manip_planner.collision.self_collision.self_collision_pairs` (invalid SRDF text).
    """
    shapes = self_collision_shapes(robot, capsules, fitted)
    if cache_disabled():
        return self_collision_pairs(robot, shapes, srdf_xml)
    key = pairs_key(robot, shapes, srdf_xml)
    path = pairs_cache_path(key, directory)
    found = _read(path, key, shapes)
    if found is not None:
        return found
    pairs = self_collision_pairs(robot, shapes, srdf_xml)
    entry = {"format": FORMAT, "key": key, "links": [c.link for c in shapes], "pairs": [list(p) for p in pairs]}
    write_entry(path, entry)
    return pairs
