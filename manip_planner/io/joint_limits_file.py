"""Read a MoveIt-style ``joint_limits.yaml`` and merge it over a robot's limits (METHOD.md section 9).

``load_joint_limits(path, robot)`` reads the file and hands the parsed mapping to
:func:`manip_planner.kinematics.joint_limits.merge_joint_limits`. ``path = ""`` selects the
default shipped for the robot (``config/joint_limits_<robot.name>.yaml``: ``ur10`` and
``panda``), found in the source tree, in the ament share directory
``share/manip_planner/config`` of an installed package, or under ``sys.prefix``.
A robot without a shipped default keeps its URDF limits (no acceleration limits).

The parsed mapping of a file is kept in the user's cache directory
(:mod:`manip_planner.io.cache_files`), keyed by a hash of the file's text, when it survives
a JSON round trip unchanged (every MoveIt joint-limits file does): a one-shot command then
neither imports nor runs the YAML parser. Any other content is parsed every time.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from typing import List, Optional

from manip_planner.exceptions import InvalidInputError
from manip_planner.io.cache_files import cache_directory, cache_disabled, read_entry, write_entry
from manip_planner.kinematics.joint_limits import merge_joint_limits
from manip_planner.kinematics.robot_model import RobotModel

__all__ = ["load_joint_limits", "default_joint_limits_path", "read_joint_limits_yaml"]

PACKAGE = "manip_planner"
#: Format version of the cache files of parsed joint-limits files.
FORMAT = 1


def _candidate_dirs() -> List[str]:
    here = os.path.dirname(os.path.abspath(__file__))
    dirs = [os.path.normpath(os.path.join(here, "..", "..", "config"))]
    try:  # an installed ROS package
        from ament_index_python.packages import get_package_share_directory

        dirs.append(os.path.join(get_package_share_directory(PACKAGE), "config"))
    except Exception:  # not installed as a ROS package, or no ament_index: other places
        pass
    dirs.append(os.path.join(sys.prefix, "share", PACKAGE, "config"))
    return dirs


def default_joint_limits_path(robot_name: str) -> Optional[str]:
    """Path of the shipped ``joint_limits_<robot_name>.yaml``, or None when there is none."""
    name = f"joint_limits_{robot_name}.yaml"
    for d in _candidate_dirs():
        path = os.path.join(d, name)
        if os.path.isfile(path):
            return path
    return None


def read_joint_limits_yaml(path: str, field: str = "joint_limits") -> dict:
    """Parse a joint-limits YAML file into a mapping.

    Raises
    ------
    InvalidInputError
        ``field`` names the option; unreadable file, not YAML, or not a mapping.
    """
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise InvalidInputError(field, path, f"cannot be read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise InvalidInputError(field, path, "is not a text (YAML) file") from None
    data = _parse_cached(text, path, field)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise InvalidInputError(field, path, "must hold a mapping with a 'joint_limits' key (MoveIt format)")
    return data


def _parse(text: str, path: str, field: str):
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InvalidInputError(field, path, f"is not valid YAML: {str(exc).splitlines()[0]}") from None


def _parse_cached(text: str, path: str, field: str):
    """``yaml.safe_load(text)``, through the cache file of this text when there is one."""
    if cache_disabled():
        return _parse(text, path, field)
    key = hashlib.sha256(text.encode("utf-8")).hexdigest()
    cache_path = cache_directory() / f"joint_limits-{key}.json"
    entry = read_entry(cache_path, key, FORMAT)
    if entry is not None and "data" in entry:
        return entry["data"]
    data = _parse(text, path, field)
    try:
        same = json.loads(json.dumps(data, allow_nan=False)) == data
    except (TypeError, ValueError):  # not JSON data (dates, non-string keys, NaN): not cached
        same = False
    if same:
        write_entry(cache_path, {"format": FORMAT, "key": key, "data": data})
    return data


def load_joint_limits(path: str, robot: RobotModel) -> RobotModel:
    """``robot`` with the limits of a joint-limits file merged over its own.

    Parameters
    ----------
    path : str
        A MoveIt-style ``joint_limits.yaml``; ``""`` (or None) = the shipped default of
        ``robot.name`` if there is one and it names joints of ``robot``, else ``robot``
        unchanged.
    robot : RobotModel

    Returns
    -------
    RobotModel

    Raises
    ------
    InvalidInputError
        Unreadable or non-YAML file (field ``joint_limits``), and every error of
        :func:`~manip_planner.kinematics.joint_limits.merge_joint_limits` (field
        ``joint_limits.<joint>.<key>``).
    """
    if not path:
        path = default_joint_limits_path(robot.name)
        if path is None:
            return robot
        spec = read_joint_limits_yaml(path)
        # a URDF that only shares the name (e.g. prefixed joints): the default is not its file
        if not set(spec.get("joint_limits") or {}) & set(robot.joint_names):
            return robot
        return merge_joint_limits(robot, spec)
    spec = read_joint_limits_yaml(str(path))
    return merge_joint_limits(robot, spec)
