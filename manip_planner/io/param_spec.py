"""A node parameter's declaration, without ROS: name, default, type, description, range.

:class:`ParamType` holds the ``rcl_interfaces.msg.ParameterType`` values (equal integers),
so the table of parameters (:mod:`manip_planner.io.parameters`) is plain data the node
(:mod:`manip_planner.msg_adapters.params`: descriptors, declaration), replay and the CLI
share.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any, Optional, Tuple

__all__ = ["ParamType", "ParamSpec"]


class ParamType(enum.IntEnum):
    """Parameter types, the values of ``rcl_interfaces.msg.ParameterType``."""

    PARAMETER_NOT_SET = 0
    PARAMETER_BOOL = 1
    PARAMETER_INTEGER = 2
    PARAMETER_DOUBLE = 3
    PARAMETER_STRING = 4
    PARAMETER_BYTE_ARRAY = 5
    PARAMETER_BOOL_ARRAY = 6
    PARAMETER_INTEGER_ARRAY = 7
    PARAMETER_DOUBLE_ARRAY = 8
    PARAMETER_STRING_ARRAY = 9


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    Attributes
    ----------
    name : str
    default : Any
        Default value; its type (with ``type``) is the parameter's static type.
    type : int
        :class:`ParamType` (equal to the ``rcl_interfaces.msg.ParameterType`` constant).
    description : str
        Shown by ``ros2 param describe``; carries the unit.
    range : tuple, optional
        ``(low, high)`` inclusive; a FloatingPointRange or IntegerRange in the descriptor.
    choices : tuple of str, optional
        Allowed string values (listed in ``additional_constraints``).
    read_only : bool
        Fixed after start-up.
    """

    name: str
    default: Any
    type: int
    description: str
    range: Optional[Tuple[float, float]] = None
    choices: Optional[Tuple[str, ...]] = None
    read_only: bool = False

    def descriptor(self):
        """The ``rcl_interfaces/ParameterDescriptor`` declared for it (:func:`msg_adapters.params.descriptor_of`)."""
        from manip_planner.msg_adapters.params import descriptor_of

        return descriptor_of(self)
