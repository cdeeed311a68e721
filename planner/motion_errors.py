"""Errors of arm motion planning: each carries the diagnostics a user needs to act on it."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from softhand_common.errors import RuntimeFailureError


class MotionError(RuntimeFailureError):
    """Root of the motion planner's failures (IK, trajectories, limit and collision checks)."""


@dataclass(frozen=True)
class PlanAttempt:
    """One way to a grasp that failed: which pre-grasp configuration, which way to it, where.

    ``via_height_m`` is None for the direct transfer and for the check of the pre-grasp
    configuration itself (``segment`` ``pre_grasp``); ``cause`` is the short form the summary
    counts (``collision a4_link/coupler on pre_grasp``), ``reason`` the error's own line.
    """

    candidate: int  # index of the pre-grasp configuration, 0 = the one nearest the start
    via_height_m: float | None
    segment: str
    cause: str
    reason: str

    def to_json(self) -> dict:
        """The attempt as the ``--json`` outputs print it (``via_height_m`` in metres)."""
        return {
            "candidate": self.candidate,
            "via_height_m": self.via_height_m,
            "segment": self.segment,
            "cause": self.cause,
            "reason": self.reason,
        }


def failure_cause(error: MotionError, segment: str) -> str:
    """What stopped one attempt, short enough to count: the kind of failure and where."""
    link = getattr(error, "link", None)
    obstacle = getattr(error, "obstacle", None)
    if link is not None and obstacle is not None:
        return f"collision {link}/{str(obstacle).removeprefix('hand link ')} on {segment}"
    if hasattr(error, "slowdown") and hasattr(error, "max_slowdown"):
        return f"slow-down limit on {segment}"  # LineSlowdownError: the line would crawl
    quantity = getattr(error, "quantity", None)
    if quantity is not None:
        return f"{quantity} limit on {segment}"
    if hasattr(error, "position_error_m") and hasattr(error, "angle_error_rad"):
        return f"line lost on {segment}"  # PathTrackingError: IK left the Cartesian line
    reason = getattr(error, "reason", None)
    if reason is not None:
        return f"IK {getattr(reason, 'value', reason)} on {segment}"
    return f"{type(error).__name__} on {segment}"


def attempts_summary(attempts: list[PlanAttempt]) -> str:
    """``(9 attempts: 4 collision ..., 3 acceleration limit on approach, ...)``, most first."""
    counts = Counter(a.cause for a in attempts)
    order = sorted(counts, key=lambda cause: -counts[cause])  # stable: first seen first on ties
    parts = ", ".join(f"{counts[cause]} {cause}" for cause in order)
    noun = "attempt" if len(attempts) == 1 else "attempts"
    return f"({len(attempts)} {noun}: {parts})"


def with_attempts(error: MotionError, attempts: list[PlanAttempt]) -> MotionError:
    """The first failure, carrying every attempt and ending its message with their summary.

    Its type stays the first failure's (callers catch ``CollisionError`` and the like); the
    operator's one line then says what stopped every other attempt too.
    """
    error.attempts = len(attempts)
    error.failed_attempts = tuple(attempts)
    first_line = str(error).splitlines()[0] if str(error) else type(error).__name__
    error.args = (f"{first_line} {attempts_summary(attempts)}",)
    return error
