"""What one grasp attempt yields: the record the campaign stores and the CLI prints."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any


class Verdict(StrEnum):
    """How a grasp attempt ended."""

    STABLE = "stable"  # object still in the hand and slower than the tolerance at the end
    UNSTABLE = "unstable"  # object dropped, or still moving at the end
    INFEASIBLE = "infeasible"  # the start pose interpenetrates the object: never stepped
    ERROR = "error"  # the simulation itself failed (kept so a campaign can go on)


@dataclass(frozen=True)
class Contact:
    """One hand-object contact at the end of the attempt (world frame)."""

    link: str
    point_m: tuple[float, float, float]
    normal_force_N: float


@dataclass(frozen=True)
class TrialOutcome:
    """The per-trial record of issue 3: verdict, indices, final state, costs."""

    verdict: Verdict
    closure_index_pct: float | None  # eq. 4, percent; None when never stepped
    net_force_N: float | None  # eq. 5; None when never stepped
    final_q_rad: dict[str, float] = field(default_factory=dict)
    contacts: list[Contact] = field(default_factory=list)
    object_displacement_m: float | None = None  # of its centre of mass, start to end
    object_final_speed_mps: float | None = None
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    physics_steps: int = 0
    ended_early: bool = False
    reason: str = ""  # why infeasible / error / unstable (e.g. "object fell", "penetration 4.1 mm")

    def to_json(self) -> dict[str, Any]:
        """Plain JSON-ready dict (verdict as its string)."""
        data = asdict(self)
        data["verdict"] = self.verdict.value
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> TrialOutcome:
        """Inverse of ``to_json``."""
        data = dict(data)
        data["verdict"] = Verdict(data["verdict"])
        data["contacts"] = [
            Contact(c["link"], tuple(c["point_m"]), c["normal_force_N"])
            for c in data.get("contacts", [])
        ]
        return cls(**data)
