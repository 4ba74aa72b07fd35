"""Turning a URDF into the serial chain a :class:`~manip_planner.kinematics.robot_model.RobotModel` plans.

What pinocchio's URDF model needs before it is one angle (or length) per planned joint
(METHOD.md section 27): continuous joints as revolute joints within
:data:`CONTINUOUS_RANGE`, locked joints that share a link's name renamed for
``pin.buildReducedModel``, and frame look-up by name that prefers the link.
"""

from __future__ import annotations

import math
from typing import Optional

import pinocchio as pin

from manip_planner.exceptions import RobotModelError, UnknownFrameError

__all__ = ["CONTINUOUS_RANGE", "continuous_as_revolute", "frame_id_by_name", "rename_locked_joints_named_as_links"]

#: Position range (rad) a URDF ``continuous`` joint is planned in: two turns each way of 0,
#: as the UR arms' own limits; a joint_limits.yaml ``has_position_limits`` entry narrows it.
CONTINUOUS_RANGE = (-2.0 * math.pi, 2.0 * math.pi)


def frame_id_by_name(model: pin.Model, field: str, name: str) -> int:
    """Id of the frame ``name``; a link (BODY frame) wins over a joint or fixed joint of the same name.

    Raises
    ------
    UnknownFrameError
        When no frame has that name (the message lists the link names).
    """
    if not isinstance(name, str) or not model.existFrame(name):
        links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise UnknownFrameError(field, name, f"not a frame of the model; links: {links}")
    for kind in (pin.FrameType.BODY, pin.FrameType.OP_FRAME, pin.FrameType.FIXED_JOINT, pin.FrameType.JOINT):
        if model.existFrame(name, kind):
            return model.getFrameId(name, kind)
    return model.getFrameId(name)  # pragma: no cover - every frame has one of the types above


def continuous_as_revolute(urdf_xml: str, urdf_path: Optional[str] = None):
    """The URDF with every ``continuous`` joint turned into a revolute joint within :data:`CONTINUOUS_RANGE`.

    pinocchio models a continuous joint by (cos, sin) (nq = 2); the planner's configuration
    is one angle per joint, so the angle is planned over two turns each way of 0. The
    joint's ``<limit>`` velocity and effort are kept (a missing velocity is reported by
    :class:`~manip_planner.kinematics.robot_model.RobotModel`).

    Returns
    -------
    xml : str
        The document pinocchio builds the kinematics from (``urdf_xml`` itself when it has
        no continuous joint).
    names : frozenset of str
        The converted joints.
    """
    if "continuous" not in urdf_xml:
        return urdf_xml, frozenset()
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(urdf_xml)
    except ET.ParseError as exc:
        raise RobotModelError("urdf", urdf_path or "<xml string>", f"cannot be parsed: {exc}") from None
    names = []
    for joint in root.iter("joint"):
        if joint.get("type") != "continuous":
            continue
        joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit")
        limit.set("lower", repr(CONTINUOUS_RANGE[0]))
        limit.set("upper", repr(CONTINUOUS_RANGE[1]))
        limit.attrib.setdefault("effort", "0")
        limit.attrib.setdefault("velocity", "0")
        names.append(joint.get("name"))
    if not names:
        return urdf_xml, frozenset()
    return ET.tostring(root, encoding="unicode"), frozenset(names)


def rename_locked_joints_named_as_links(model: pin.Model, lock_ids) -> None:
    """Rename (in place) locked joints that share their name with a link, as ``"<name> (joint)"``.

    ``pin.buildReducedModel`` turns a locked joint into a fixed-joint frame of the joint's
    name and refuses a name that a link frame already has (e.g. the SO-100's ``gripper``
    joint and link). Locked joints are not planned, so their names are free.
    """
    links = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
    for j in lock_ids:
        name = model.names[j]
        if name not in links:
            continue
        new = f"{name} (joint)"
        for fid in range(len(model.frames)):
            frame = model.frames[fid]
            if frame.type == pin.FrameType.JOINT and frame.name == name:
                frame.name = new
                model.frames[fid] = frame
        model.names[j] = new
