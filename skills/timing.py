"""Time-parametrisation of joint paths and the tracking monitor that executes them.

* :func:`time_optimal` runs TOPP-RA (toppra, seidel solver, the only one the wheel has) under
  joint velocity and acceleration limits, samples the result at the control rate and then
  **enforces the limits at every sample**: TOPP-RA only constrains its grid points (STACK.md:
  |qdd| reaches 1.025x the limit between them), so the sampled trajectory is uniformly slowed
  down by the smallest factor that brings every sample (velocity, acceleration, and the finite
  differences the position-controlled robot actually sees) within the limits.
* :func:`trapezoidal` is the baseline for ``bench/timing_vs_trapezoid.py``: each segment between
  consecutive waypoints is a synchronised trapezoidal profile (all joints start and stop
  together, the slowest joint sets the duration), stopping at every waypoint.
* :class:`TrackingMonitor` compares measured joints with the reference a few control periods
  behind (position control lags); a deviation beyond ``bound`` for ``patience`` consecutive steps
  is a ``tracking_error``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from arch_bt.errors import ArchError

log = logging.getLogger(__name__)

# toppra warns ("A numerical error occurs...", "Fail to parametrize path") on every path it cannot
# parametrise; time_optimal handles that case and logs it once in its own words, so toppra's
# logger is lowered to errors here, once (an application that sets toppra's level after
# importing this module overrides it; one that set it before keeps its own).
if logging.getLogger("toppra").level == logging.NOTSET:
    logging.getLogger("toppra").setLevel(logging.ERROR)


class TimingError(ArchError):
    """Bad input to the time parametrisation (shapes, non-positive limits)."""


@dataclass(frozen=True)
class Trajectory:
    """A joint trajectory sampled at a fixed period ``dt``: row k is time k * dt."""

    dt: float
    q: np.ndarray  # (K, dof)
    qd: np.ndarray  # (K, dof)
    qdd: np.ndarray  # (K, dof)

    @property
    def duration(self) -> float:
        return (len(self.q) - 1) * self.dt

    def __len__(self) -> int:
        return len(self.q)

    def limit_ratios(self, vmax: np.ndarray, amax: np.ndarray) -> tuple[float, float]:
        """(max |qd|/vmax, max |qdd|/amax) over the samples, analytic and finite-difference."""
        v = max(np.max(np.abs(self.qd) / vmax),
                np.max(np.abs(np.diff(self.q, axis=0)) / self.dt / vmax) if len(self.q) > 1 else 0.0)
        fd_acc = np.diff(self.q, n=2, axis=0) / self.dt**2 if len(self.q) > 2 else np.zeros((1, len(vmax)))
        a = max(np.max(np.abs(self.qdd) / amax), np.max(np.abs(fd_acc) / amax))
        return float(v), float(a)


def _check_inputs(path: np.ndarray, vmax, amax) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    path = np.asarray(path, float)
    if path.ndim != 2 or len(path) < 2:
        raise TimingError(f"path must be (N>=2, dof), got shape {path.shape}")
    vmax, amax = np.asarray(vmax, float), np.asarray(amax, float)
    if vmax.shape != (path.shape[1],) or amax.shape != (path.shape[1],):
        raise TimingError(f"limits must have shape ({path.shape[1]},)")
    if np.any(vmax <= 0) or np.any(amax <= 0):
        raise TimingError("velocity and acceleration limits must be positive")
    return path, vmax, amax


def _dedupe(path: np.ndarray) -> np.ndarray:
    keep = [0] + [i for i in range(1, len(path)) if np.max(np.abs(path[i] - path[i - 1])) > 1e-9]
    return path[keep]


def time_optimal(path: np.ndarray, vmax, amax, dt: float, gridpoints: int | None = None) -> Trajectory:
    # ``gridpoints``: a uniform grid of that many intervals instead of toppra's proposal
    """TOPP-RA through the waypoints of ``path`` (a cubic spline, zero velocity at both ends),
    sampled every ``dt`` and scaled so that every sample respects ``vmax`` and ``amax``."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    path, vmax, amax = _check_inputs(path, vmax, amax)
    path = _dedupe(path)
    if len(path) < 2:
        z = np.zeros_like(path)
        return Trajectory(dt, path.copy(), z, z)
    # arc-length-like knots (max joint change) keep the spline close to the polyline
    seg = np.max(np.abs(np.diff(path, axis=0)), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    s /= s[-1]
    spline = ta.SplineInterpolator(s, path, bc_type="clamped")
    if gridpoints is None:
        # toppra's own proposal. A uniform grid with 2 points per waypoint interval puts grid
        # points on the spline knots and returned 15-30x too slow trajectories (measured).
        from toppra.interpolator import propose_gridpoints

        grid = propose_gridpoints(spline, max_err_threshold=1e-3, max_iteration=100,
                                  max_seg_length=0.02)
    else:
        grid = np.linspace(0, 1, gridpoints + 1)
    pcs = [constraint.JointVelocityConstraint(np.c_[-vmax, vmax]),
           constraint.JointAccelerationConstraint(np.c_[-amax, amax])]
    inst = algo.TOPPRA(pcs, spline, gridpoints=grid,
                       solver_wrapper="seidel", parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0, 0)
    if traj is None:
        # Seen on paths a fraction of a milliradian long (a planner's start and goal almost
        # equal): the spline's parametrisation degenerates. The synchronised trapezoid through
        # the same waypoints always exists and respects the limits (it rests at each waypoint).
        log.info("timing: TOPP-RA found no parametrisation for a %d-point path %.2g rad long; "
                 "using the trapezoidal profile", len(path), float(np.sum(seg)))
        return trapezoidal(path, vmax, amax, dt)[1]
    T = float(traj.duration)
    scale = 1.0
    for _ in range(8):  # converges in one or two rounds
        # a whole number of control periods: uniform samples, the last one exactly at the end
        n = max(1, int(np.ceil(T * scale / dt - 1e-9)))
        scale = n * dt / T
        u = np.arange(n + 1) * dt / scale
        u[-1] = T
        out = Trajectory(dt, traj(u), traj(u, 1) / scale, traj(u, 2) / scale**2)
        rv, ra = out.limit_ratios(vmax, amax)
        k = max(rv, np.sqrt(ra))
        if k <= 1.0:
            return out
        scale *= k * 1.0005
    log.warning("timing: limits still exceeded after rescaling (%.4f)", k)
    return out


def _sync_segment(d: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> tuple[float, float]:
    """Shared normalised rest-to-rest profile s: 0 -> 1 for a segment of joint changes ``d``:
    returns (total time T, acceleration time ta). Every joint i follows a + s(t) * d_i, so the
    normalised limits are V = min vmax_i/|d_i| and A = min amax_i/|d_i|."""
    ad = np.abs(d)
    moving = ad > 1e-12
    if not np.any(moving):
        return 0.0, 0.0
    V = float(np.min(vmax[moving] / ad[moving]))
    A = float(np.min(amax[moving] / ad[moving]))
    if V * V / A < 1.0:  # reaches cruise speed
        return 1.0 / V + V / A, V / A
    ta = float(np.sqrt(1.0 / A))
    return 2.0 * ta, ta


def trapezoidal(path: np.ndarray, vmax, amax, dt: float | None = None) -> tuple[float, Trajectory | None]:
    """Synchronised trapezoidal profile (all joints start and stop together), rest at every
    waypoint. Returns (duration, trajectory sampled at ``dt``, or None without ``dt``)."""
    path, vmax, amax = _check_inputs(path, vmax, amax)
    path = _dedupe(path)
    segs = [(a, b, *_sync_segment(b - a, vmax, amax)) for a, b in zip(path[:-1], path[1:])]
    total = float(sum(T for *_, T, _ in segs))
    if dt is None:
        return total, None
    rows_q, rows_qd, rows_qdd = [], [], []
    for a, b, T, ta in segs:
        d = b - a
        vpk = 1.0 / (T - ta)
        acc = vpk / ta
        for tk in np.arange(0.0, T, dt):
            if tk < ta:
                sv, vd, ad = 0.5 * acc * tk**2, acc * tk, acc
            elif tk < T - ta:
                sv, vd, ad = 0.5 * acc * ta**2 + vpk * (tk - ta), vpk, 0.0
            else:
                r = T - tk
                sv, vd, ad = 1.0 - 0.5 * acc * r**2, acc * r, -acc
            rows_q.append(a + sv * d)
            rows_qd.append(vd * d)
            rows_qdd.append(ad * d)
    rows_q.append(path[-1])
    rows_qd.append(np.zeros_like(path[-1]))
    rows_qdd.append(np.zeros_like(path[-1]))
    return total, Trajectory(dt, np.array(rows_q), np.array(rows_qd), np.array(rows_qdd))


@dataclass
class TrackingMonitor:
    """Measured vs reference joints. ``lag`` control periods of delay are allowed (position
    control follows its target a few steps behind); ``bound`` rad (max over joints) for
    ``patience`` consecutive steps trips it."""

    bound: float = 0.05
    lag: int = 3
    patience: int = 3
    worst: float = 0.0
    _over: int = 0

    def error(self, traj: Trajectory, k: int, q_measured: np.ndarray) -> float:
        """Distance from the measured joints to the nearest reference sample in [k-lag, k]."""
        lo = max(0, k - self.lag)
        hi = min(len(traj) - 1, k)
        ref = traj.q[lo:hi + 1]
        return float(np.min(np.max(np.abs(ref - q_measured), axis=1)))

    def update(self, traj: Trajectory, k: int, q_measured: np.ndarray) -> bool:
        """True once tracking has failed."""
        e = self.error(traj, k, q_measured)
        self.worst = max(self.worst, e)
        self._over = self._over + 1 if e > self.bound else 0
        return self._over >= self.patience


__all__ = ["Trajectory", "time_optimal", "trapezoidal", "TrackingMonitor", "TimingError"]
