"""What an episode measured (``EpisodeMetrics``) and a paired per-seed ratio of two arms
with its bootstrap CI (``PairedRatio``), each with one JSON form (``to_json``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .. import metrics

__all__ = ["EpisodeMetrics", "PairedRatio", "TOP_FRACTION"]

TOP_FRACTION = 0.01
"""The fraction of the executed samples whose share of the acceleration integral
``EpisodeMetrics.top1_share`` reports."""

_SERIES = {"series": True}  # a per-episode sequence: kept, not averaged over seeds
_CAST = {"float": float, "int": int, "bool": bool}  # a scalar field's declared type


@dataclass(frozen=True)
class EpisodeMetrics:
    """The figures of one closed-loop episode (``run_episode``), measured on the executed
    motion and MuJoCo's ground truth. ``scalars()`` are averaged over seeds; the fetch and
    take orders are kept per episode."""

    smoothness: float
    """Eq. 12 on the executed motion at ``LoopConfig.smooth_dt``: the mean of
    sum_j qdd_j^2 over the samples, rad^2/s^4."""
    accel_integral: float
    """``int sum_j qdd_j^2 dt`` over the episode (eq. 12 times its span), rad^2/s^3."""
    accel_per_delivery: float
    """``accel_integral`` over the number of objects the robot released, rad^2/s^3 (NaN:
    none)."""
    top1_share: float
    """Share (0-1) of ``accel_integral`` held by the top 1 % of the samples (at least
    one; NaN: no acceleration at all)."""
    mhd_cm: float
    """Modified Hausdorff distance of the moving hand over the 1 s horizon, the mixture's
    mean against the truth, over the replanning steps whose hand moves, cm."""
    mhd_hold_cm: float
    """The same for the current pose held still, cm."""
    mhd_cv_cm: float
    """The same for a constant-velocity forecast, cm."""
    mhd_windows: int
    """Replanning steps the three MHD figures average over."""
    mhd_frames_cm: float
    """``mhd_cm`` at every second sensed frame of the episode (the steps fall where the
    robot's moves put them, which can oversample a reach's onset), cm."""
    mhd_frames_cv_cm: float
    """``mhd_cv_cm`` at every second sensed frame, cm."""
    mhd_frames_hold_cm: float
    """``mhd_hold_cm`` at every second sensed frame, cm."""
    mhd_frames_windows: int
    """Sensed frames the three frame figures average over."""
    hand_sd_end_cm: float
    """Over the same frames, the RMS of the predicted moving hand's sd per axis at the
    horizon's last frame (the eq. 4 mixture: within-action variance plus the spread of
    the action means), cm."""
    hand_err_end_cm: float
    """The RMS error per axis of the mixture mean there, cm: beside ``hand_sd_end_cm``,
    how large the predicted hand is against how far off it is."""
    predict_ms_p50: float
    """Median prediction time per step (the first step left out), ms."""
    predict_ms_p99: float
    """99th percentile of the prediction time per step, ms."""
    plan_ms_p50: float
    """Median planning time per step (the first step left out), ms."""
    plan_ms_p99: float
    """99th percentile of the planning time per step, ms."""
    completion_s: float
    """Simulated time when the episode ended, s."""
    human_done_s: float
    """When the person finished their last take, s (NaN: they never did)."""
    delay_s: float
    """Time the robot waited or yielded instead of following a plan, s."""
    human_wait_s: float
    """Time the person waited for a delivery, s."""
    contacts: int
    """Robot-human contact events (runs of consecutive physics steps in contact)."""
    contact_s: float
    """Total robot-human contact time, s."""
    contact_step_fraction: float
    """Share (0-1) of the replanning steps with a contact."""
    min_distance_m: float
    """Closest robot-human approach over the physics steps, m (NaN: no scene)."""
    ok_fraction: float
    """Share (0-1) of the planning steps whose plan (or the kept motion) passed the check."""
    plan_steps: int
    """Steps that planned."""
    unsafe_brakes: int
    """Steps where even braking failed the check."""
    escapes: int
    """Of those, steps that ran the least risky plan instead of braking."""
    slowed: int
    """Moves slowed down: failed plans replaced by the slower plan (``LoopConfig.slower``)
    and detours by the slower move (``LoopConfig.detour_ratio``)."""
    yields: int
    """Detours replaced by braking to let the person pass."""
    rechecks_failed: int
    """Moves' last seconds whose committed track broke the bound against a new
    prediction and were replanned (``LoopConfig.recheck``)."""
    dwells_cut: int
    """Dwells ended early because holding the pose broke the bound."""
    compiles: int
    """XLA backend compiles during the episode (0: everything compiled before)."""
    realtime_factor: float
    """Simulated seconds per wall-clock second."""
    tracking_error_rad: float
    """Largest joint deviation of the executed motion from the committed track, rad (0 in
    kinematic playback)."""
    finished: bool
    """The person finished and the robot fetched every object."""
    fetch_order: tuple[int, ...] = field(default=(), metadata=_SERIES)
    """Object ids in the order the robot fetched them."""
    person_order: tuple[int, ...] = field(default=(), metadata=_SERIES)
    """Object ids in the order the person took them."""

    @classmethod
    def scalars(cls) -> tuple[str, ...]:
        """The names of the fields averaged over seeds (all but the orders)."""
        return tuple(f.name for f in dataclasses.fields(cls) if not f.metadata.get("series"))

    def to_json(self) -> dict:
        """``{field: value}``: each scalar as the Python type its field declares (NaN
        kept), the orders as lists of ints."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.metadata.get("series"):
                out[f.name] = [int(x) for x in v]
            else:
                out[f.name] = _CAST[f.type](v)
        return out

    @classmethod
    def from_json(cls, d: dict) -> EpisodeMetrics:
        """The inverse of ``to_json`` (e.g. the episodes of a reproduction's JSON)."""
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [k for k in names if k not in d]
        if missing:
            raise ValueError(
                f"the episode's JSON lacks {missing}: it was written by another version of "
                "iamp-jax; rerun the episode to measure them."
            )
        series = {k: tuple(int(x) for x in d[k]) for k in names if k not in cls.scalars()}
        return cls(**{k: d[k] for k in cls.scalars()}, **series)


@dataclass(frozen=True)
class PairedRatio:
    """A figure of one arm over another's, seed by seed, with the median's bootstrap CI
    (``metrics.bootstrap_ci``: percentile bootstrap over the seeds, 2000 resamples, seed 0,
    so it is deterministic)."""

    per_seed: tuple[float, ...]
    """(S,) the ratio per seed (NaN where it is undefined: a NaN figure or a zero
    denominator)."""
    median: float
    """Median of the finite ratios (NaN: none)."""
    ci95: tuple[float, float]
    """Bootstrap 95 % CI of the median; ``(x, x)`` with one finite ratio, (NaN, NaN) with
    none."""

    @classmethod
    def of(cls, num, den, n: int = 2000, seed: int = 0) -> PairedRatio:
        """``num / den`` per seed, from (S,) figures of the two arms on the same seeds."""
        num, den = np.asarray(num, np.float64), np.asarray(den, np.float64)
        if num.shape != den.shape or num.ndim != 1:
            raise ValueError(
                f"num and den must be (S,) figures of the same seeds, got {num.shape} and "
                f"{den.shape}."
            )
        with np.errstate(divide="ignore", invalid="ignore"):
            r = num / den
        r = np.where(np.isfinite(r), r, np.nan)
        ok = r[np.isfinite(r)]
        if ok.size == 0:
            return cls(tuple(r.tolist()), float("nan"), (float("nan"), float("nan")))
        ci = metrics.bootstrap_ci(ok, np.median, n=n, level=0.95, seed=seed)
        return cls(tuple(r.tolist()), float(np.median(ok)), ci)

    def to_json(self) -> dict:
        """``{"per_seed": [...], "median": x, "ci95": [lo, hi]}``."""
        return dict(per_seed=list(self.per_seed), median=self.median, ci95=list(self.ci95))
