"""Errors of the bag package."""

from __future__ import annotations

from typing import Optional

from manip_planner.exceptions import ManipPlannerError

__all__ = ["BagLogError"]


class BagLogError(ManipPlannerError):
    """A run log cannot be written or a bag cannot be read.

    Parameters
    ----------
    path : str or Path
        The file or folder concerned.
    reason : str
        What went wrong.
    code : str, optional
        Machine-readable code: ``"log_unwritable"`` (default: folder or file cannot be
        created or written), ``"log_closed"`` (write after close), ``"bag_unreadable"``
        (not an MCAP bag / corrupt), ``"unknown_message_type"`` (type not installed).
    """

    code = "log_unwritable"

    def __init__(self, path, reason: str, code: Optional[str] = None):
        self.path = str(path)
        self.reason = reason
        if code is not None:
            self.code = code
        super().__init__(f"{self.path}: {reason}")
