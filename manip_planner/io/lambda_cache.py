"""lambda_max kept across processes in the user's cache directory (METHOD.md section 18).

Estimating the largest manipulability of an arm (:func:`~manip_planner.kinematics.manipulability.estimate_lambda_max`)
takes tens of milliseconds; every ``manip-plan`` call and every new planner process
would repeat it. :func:`load_or_estimate` reads it from
``$XDG_CACHE_HOME/manip_planner`` (default ``~/.cache/manip_planner``), one small JSON
file per :func:`~manip_planner.kinematics.manipulability.lambda_max_key` (URDF hash,
frames, joints, kind, joint placements and position limits, estimator settings), and
puts it into the process cache of
:class:`~manip_planner.kinematics.manipulability.ManipulabilityModel`, so a
:class:`~manip_planner.planner.Planner` built afterwards without ``lambda_max`` uses it.

A missing, unreadable, corrupted or mismatching file is never an error: the estimate
is computed (exactly as without a cache) and the file rewritten; a cache directory that
cannot be written is skipped. ``MANIP_PLANNER_NO_CACHE=1`` turns the file cache off.
"""

from __future__ import annotations

import math
import os
import pathlib
from typing import Optional

import numpy as np

from manip_planner.io.cache_files import (
    NO_CACHE_ENV,
    cache_directory,
    cache_disabled,
    log_debug,
    read_entry,
    write_entry,
)
from manip_planner.kinematics.manipulability import ManipulabilityModel, lambda_max_key, remember_lambda_max
from manip_planner.kinematics.robot_model import RobotModel

__all__ = ["load_or_estimate", "cache_directory", "cache_path", "NO_CACHE_ENV"]

#: Format version of the cache files.
FORMAT = 1


def cache_path(robot: RobotModel, kind: str = "full", directory: Optional[os.PathLike] = None) -> pathlib.Path:
    """The cache file of ``robot``'s lambda_max of ``kind``."""
    folder = pathlib.Path(directory) if directory is not None else cache_directory()
    return folder / f"lambda_max-{lambda_max_key(robot, kind)}.json"


def _read(path: pathlib.Path, key: str, robot: RobotModel):
    """``(lambda_max, q_max)`` from a valid cache file, else None."""
    entry = read_entry(path, key, FORMAT)
    if entry is None:
        return None
    try:
        lam = float(entry["lambda_max"])
        q = np.array(entry["q_max"], dtype=float).reshape(-1)
    except (ValueError, TypeError, KeyError) as exc:
        log_debug(__name__, "lambda_max cache %s unreadable (%s): estimating again", path, exc)
        return None
    if not (math.isfinite(lam) and lam > 0.0 and q.size == robot.n_dof and bool(np.all(np.isfinite(q)))):
        log_debug(__name__, "lambda_max cache %s does not match this robot: estimating again", path)
        return None
    return lam, q


def _write(path: pathlib.Path, key: str, lam: float, q: np.ndarray) -> None:
    """Write the entry atomically (:func:`~manip_planner.io.cache_files.write_entry`); errors are skipped."""
    write_entry(path, {"format": FORMAT, "key": key, "lambda_max": float(lam), "q_max": [float(v) for v in q]})


def load_or_estimate(robot: RobotModel, kind: str = "full", directory: Optional[os.PathLike] = None) -> float:
    """lambda_max of ``robot`` and ``kind``: from the cache file, else estimated and written there.

    Parameters
    ----------
    robot : RobotModel
    kind : str
        ``"full"`` or ``"translation"`` (``PlannerConfig.manipulability``).
    directory : path, optional
        Cache directory (default :func:`cache_directory`).

    Returns
    -------
    float
        The estimate (dimensionless), also put into the process cache of
        :class:`~manip_planner.kinematics.manipulability.ManipulabilityModel`.
    """
    if cache_disabled():
        return float(ManipulabilityModel(robot, kind=kind).lambda_max)
    key = lambda_max_key(robot, kind)
    path = cache_path(robot, kind, directory)
    found = _read(path, key, robot)
    if found is not None:
        remember_lambda_max(robot, kind, *found)
        return found[0]
    model = ManipulabilityModel(robot, kind=kind)  # estimates (or uses this process's estimate)
    _write(path, key, model.lambda_max, model.lambda_max_configuration)
    return float(model.lambda_max)
