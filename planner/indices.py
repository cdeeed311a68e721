"""Campaign-level numbers of the paper's Tables I and II, from stored trials.

Definitions (Bonilla et al., "Grasping with Soft Hands", section on results):
- successful postures: trials (palm poses) that ended in a stable grasp;
- successful points: distinct surface points with at least one stable roll;
- clouds: neighbourhoods investigated (one per stage-1 point with a stable roll);
- best cloud: the largest number of stable grasps in one cloud;
- CQ = 100 g_b / c_b: stable grasps over attempts, both in the best cloud. A cloud here holds
  its centre's stage-1 rolls and its members' rolls; with the paper's 8 rolls and 10 members
  that is 88 attempts, which reproduces every published CQ from its best cloud (10/88 = 11.4 %
  for the cup, 35/88 = 39.8 % for the pot). Infeasible attempts count: they were tried.
- CI and NF: the smallest and largest closure index and net force over the stable grasps
  (computed per trial by the simulation, eqs. 4 and 5).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any, Protocol


class TrialLike(Protocol):
    stage: int
    cloud: int | None
    point_index: int
    verdict: str
    closure_index_pct: float | None
    net_force_N: float | None


@dataclass(frozen=True)
class CloudStats:
    """One neighbourhood: its centre point, attempts and stable grasps."""

    center: int
    attempts: int
    stable: int

    @property
    def quality_pct(self) -> float:
        return cloud_quality_pct(self.stable, self.attempts)


@dataclass(frozen=True)
class CampaignIndices:
    """Table I and Table II for one campaign, plus the counts behind them."""

    attempts: int
    stage1_attempts: int
    stage2_attempts: int
    infeasible: int
    errors: int
    successful_postures: int
    successful_points: int
    clouds: int
    best_cloud: int  # stable grasps in the best cloud
    best_cloud_center: int | None
    best_cloud_attempts: int
    cq_pct: float | None
    ci_min_pct: float | None
    ci_max_pct: float | None
    nf_min_N: float | None
    nf_max_N: float | None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def cloud_quality_pct(stable: int, attempts: int) -> float:
    """CQ of a cloud (eq. 3): percent of its attempts that gave a stable grasp."""
    if attempts <= 0:
        raise ValueError("a cloud with no attempts has no quality")
    if not 0 <= stable <= attempts:
        raise ValueError(f"{stable} stable grasps out of {attempts} attempts")
    return 100.0 * stable / attempts


def cloud_stats(trials: Iterable[TrialLike]) -> list[CloudStats]:
    """Every investigated cloud: its centre's stage-1 rolls plus its stage-2 attempts."""
    trials = list(trials)
    centers = sorted({t.cloud for t in trials if t.stage == 2 and t.cloud is not None})
    attempts: dict[int, int] = defaultdict(int)
    stable: dict[int, int] = defaultdict(int)
    wanted = set(centers)
    for t in trials:
        center = t.point_index if t.stage == 1 else t.cloud
        if center in wanted:
            attempts[center] += 1
            stable[center] += int(t.verdict == "stable")
    return [CloudStats(c, attempts[c], stable[c]) for c in centers]


def campaign_indices(trials: Iterable[TrialLike]) -> CampaignIndices:
    """Table I and II numbers of one campaign's trials."""
    trials = list(trials)
    stable = [t for t in trials if t.verdict == "stable"]
    clouds = cloud_stats(trials)
    best = max(clouds, key=lambda c: (c.stable, c.quality_pct, -c.center), default=None)
    ci = [t.closure_index_pct for t in stable if t.closure_index_pct is not None]
    nf = [t.net_force_N for t in stable if t.net_force_N is not None]
    return CampaignIndices(
        attempts=len(trials),
        stage1_attempts=sum(t.stage == 1 for t in trials),
        stage2_attempts=sum(t.stage == 2 for t in trials),
        infeasible=sum(t.verdict == "infeasible" for t in trials),
        errors=sum(t.verdict == "error" for t in trials),
        successful_postures=len(stable),
        successful_points=len({t.point_index for t in stable}),
        clouds=len(clouds),
        best_cloud=best.stable if best else 0,
        best_cloud_center=best.center if best else None,
        best_cloud_attempts=best.attempts if best else 0,
        cq_pct=best.quality_pct if best else None,
        ci_min_pct=min(ci) if ci else None,
        ci_max_pct=max(ci) if ci else None,
        nf_min_N=min(nf) if nf else None,
        nf_max_N=max(nf) if nf else None,
    )
