"""Minimum-snap trajectories through waypoints (Richter, Bry and Roy, 2016): what a real UAV's
trajectory generator flies through a plan's waypoints, as setpoints for its tracking controller. The
simulator's flight layer flies it with ``flight.trajectory=min_snap`` (:mod:`caveat.sim.flight`).

Each of the four axes (x, y, z, unwrapped yaw) is a piecewise polynomial of degree 7, one piece per
pair of consecutive waypoints. The pieces minimise the integrated squared snap (4th derivative)
subject to: every waypoint passed exactly; velocity, acceleration, jerk and snap continuous at the
joints; the start's velocity, acceleration and jerk given (default rest), the end at rest. That is an
equality-constrained quadratic programme, solved exactly from its KKT system with ``scipy.linalg``.
Each piece is written in its normalised time ``tau = (t - t_i) / T_i`` in [0, 1], which keeps the
system well conditioned whatever the durations.

Time allocation: each piece first gets the duration of a rest-to-rest trapezoidal profile over its
length (position) and its yaw change, at ``v_max``/``a_max`` and ``yaw_rate_max``/``yaw_acc_max``;
the QP is solved, its speed, acceleration, yaw rate and yaw acceleration are measured on a fine
sampling, and the pieces that break a limit are stretched by their worst ratio (square-rooted for
accelerations) for as long as that lowers the worst ratio, then all pieces by the worst ratio, until
every limit holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import factorial

import numpy as np
from scipy import linalg

DEGREE = 7
N_COEF = DEGREE + 1
CONTINUOUS = 4  # derivatives 1..4 (velocity to snap) continuous at the joints
MIN_ORDER = 4  # snap


def _basis(tau: float, order: int) -> np.ndarray:
    """d^order/dtau^order of [1, tau, ..., tau^7] at ``tau``."""
    out = np.zeros(N_COEF)
    for k in range(order, N_COEF):
        out[k] = factorial(k) / factorial(k - order) * tau ** (k - order)
    return out


def _snap_cost() -> np.ndarray:
    """H with c^T H c = integral over [0, 1] of (d^4 p / dtau^4)^2 for p = sum c_k tau^k."""
    h = np.zeros((N_COEF, N_COEF))
    r = MIN_ORDER
    for i in range(r, N_COEF):
        for j in range(r, N_COEF):
            ci = factorial(i) / factorial(i - r)
            cj = factorial(j) / factorial(j - r)
            h[i, j] = ci * cj / (i + j - 2 * r + 1)
    return h


_H = _snap_cost()


def solve_axis(points: np.ndarray, durations: np.ndarray, start: np.ndarray | None = None,
               end: np.ndarray | None = None) -> np.ndarray:
    """Minimum-snap coefficients (M, 8), in normalised time, through ``points`` (M + 1,) with piece
    ``durations`` (M,) (s); ``start``/``end``: velocity, acceleration, jerk at the ends (default 0)."""
    points = np.asarray(points, float)
    durations = np.asarray(durations, float)
    m = len(durations)
    if len(points) != m + 1 or m < 1:
        raise ValueError(f"{len(points)} points need {len(points) - 1} durations, got {m}")
    if not np.all(durations > 0):
        raise ValueError(f"piece durations must be positive, got {durations.tolist()}")
    start = np.zeros(3) if start is None else np.asarray(start, float)
    end = np.zeros(3) if end is None else np.asarray(end, float)
    n = m * N_COEF
    q = np.zeros((n, n))
    for i, t in enumerate(durations):  # integral dt of (d^4/dt^4)^2 = T^-7 times the normalised one
        q[i * N_COEF:(i + 1) * N_COEF, i * N_COEF:(i + 1) * N_COEF] = _H / t ** (2 * MIN_ORDER - 1)
    rows, rhs = [], []

    def row(piece: int, tau: float, order: int) -> np.ndarray:
        r = np.zeros(n)  # the order-th time derivative (1/s^order) of piece at tau
        r[piece * N_COEF:(piece + 1) * N_COEF] = _basis(tau, order) / durations[piece] ** order
        return r

    for i in range(m):  # every waypoint passed
        rows += [row(i, 0.0, 0), row(i, 1.0, 0)]
        rhs += [points[i], points[i + 1]]
    for i in range(m - 1):  # velocity .. snap continuous at the joints
        for k in range(1, CONTINUOUS + 1):
            rows.append(row(i, 1.0, k) - row(i + 1, 0.0, k))
            rhs.append(0.0)
    for k in range(1, 4):  # boundary velocity, acceleration, jerk
        rows += [row(0, 0.0, k), row(m - 1, 1.0, k)]
        rhs += [start[k - 1], end[k - 1]]
    a, b = np.array(rows), np.array(rhs, float)
    # equilibrate: scaling the cost or a constraint row leaves the minimiser unchanged, and the raw
    # blocks differ by T^-7 (cost) and T^-k (k-th derivative rows), which long pieces make extreme
    q = q / np.abs(q).max()
    norms = np.abs(a).max(axis=1)
    a, b = a / norms[:, None], b / norms
    kkt = np.block([[2 * q, a.T], [a, np.zeros((len(rows), len(rows)))]])
    sol = linalg.solve(kkt, np.concatenate([np.zeros(n), b]))
    return sol[:n].reshape(m, N_COEF)


@dataclass
class Setpoints:
    """A trajectory sampled at a fixed rate: times (N,) s, position/velocity/acceleration (N, 3), yaw,
    yaw rate and yaw acceleration (N,) (rad, wrapped yaw)."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray
    yaw_acc: np.ndarray


@dataclass
class MinSnapTrajectory:
    knots: np.ndarray  # (M + 1,) times of the waypoints (s), knots[0] = 0
    coeffs: np.ndarray  # (4, M, 8): x, y, z, unwrapped yaw; normalised time per piece

    @property
    def duration(self) -> float:
        return float(self.knots[-1])

    def evaluate(self, t: np.ndarray, order: int = 0) -> np.ndarray:
        """The order-th derivative of (x, y, z, yaw) at times ``t`` (N,) -> (N, 4)."""
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration)
        piece = np.clip(np.searchsorted(self.knots, t, side="right") - 1, 0, len(self.knots) - 2)
        length = np.diff(self.knots)[piece]
        tau = (t - self.knots[piece]) / length
        k = np.arange(order, N_COEF)
        scale = np.array([factorial(j) / factorial(j - order) for j in k])
        powers = tau[:, None] ** (k - order)[None, :] * scale[None, :] / length[:, None] ** order
        return np.einsum("nk,dnk->nd", powers, self.coeffs[:, piece][:, :, k])

    def sample(self, rate: float = 50.0) -> Setpoints:
        """Setpoints every 1 / ``rate`` s, the end included."""
        if rate <= 0:
            raise ValueError(f"rate must be positive, got {rate}")
        t = np.append(np.arange(0.0, self.duration, 1.0 / rate), self.duration)
        p, v, a = (self.evaluate(t, k) for k in range(3))
        yaw = (p[:, 3] + math.pi) % (2 * math.pi) - math.pi
        return Setpoints(t, p[:, :3], v[:, :3], a[:, :3], yaw, v[:, 3], a[:, 3])


def _rest_to_rest(distance: np.ndarray, v_max: float, a_max: float) -> np.ndarray:
    """Duration (s) of a trapezoidal rest-to-rest profile over ``distance``."""
    d = np.abs(distance)
    ramp = v_max * v_max / a_max  # distance needed to reach v_max and stop again
    return np.where(d < ramp, 2.0 * np.sqrt(d / a_max), d / v_max + v_max / a_max)


def min_snap(waypoints: np.ndarray, v_max: float, a_max: float, yaw_rate_max: float, yaw_acc_max: float,
             start_vel: np.ndarray | None = None, start_yaw_rate: float = 0.0, max_iter: int = 30,
             check_rate: float = 200.0) -> MinSnapTrajectory:
    """The minimum-snap trajectory through ``waypoints`` (M + 1, 4): x, y, z (m) and yaw (rad), from
    ``start_vel`` (m/s, default rest) and ``start_yaw_rate`` to rest at the last waypoint, with every
    limit respected on a ``check_rate`` Hz sampling."""
    w = np.asarray(waypoints, float)
    if w.ndim != 2 or w.shape[1] != 4 or len(w) < 2:
        raise ValueError(f"waypoints must be (M + 1, 4) with M >= 1, got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("waypoints must be finite")
    if min(v_max, a_max, yaw_rate_max, yaw_acc_max) <= 0:
        raise ValueError("v_max, a_max, yaw_rate_max and yaw_acc_max must be positive")
    w = w.copy()
    w[:, 3] = np.unwrap(w[:, 3])
    step = np.diff(w, axis=0)
    durations = np.maximum.reduce([_rest_to_rest(np.linalg.norm(step[:, :3], axis=1), v_max, a_max),
                                   _rest_to_rest(step[:, 3], yaw_rate_max, yaw_acc_max),
                                   np.full(len(step), 1e-2)])
    v0 = np.zeros(3) if start_vel is None else np.asarray(start_vel, float)
    starts = [np.array([v0[d], 0.0, 0.0]) for d in range(3)] + [np.array([start_yaw_rate, 0.0, 0.0])]
    local, last = len(durations) > 1, math.inf
    for _ in range(max_iter):
        coeffs = np.stack([solve_axis(w[:, d], durations, starts[d]) for d in range(4)])
        traj = MinSnapTrajectory(np.concatenate([[0.0], np.cumsum(durations)]), coeffs)
        t = np.linspace(0.0, traj.duration, max(50, int(traj.duration * check_rate)))
        v, a = traj.evaluate(t, 1), traj.evaluate(t, 2)
        over = np.maximum.reduce([np.linalg.norm(v[:, :3], axis=1) / v_max,
                                  np.sqrt(np.linalg.norm(a[:, :3], axis=1) / a_max),
                                  np.abs(v[:, 3]) / yaw_rate_max, np.sqrt(np.abs(a[:, 3]) / yaw_acc_max)])
        ratio = float(over.max())
        if ratio <= 1.0 + 1e-9:
            return traj
        local = local and ratio < 0.999 * last  # stretching single pieces must keep helping
        last = ratio
        if local:  # stretch only the pieces that break a limit: one sharp turn must not slow the whole path
            piece = np.clip(np.searchsorted(traj.knots, t, side="right") - 1, 0, len(durations) - 1)
            worst = np.zeros(len(durations))
            np.maximum.at(worst, piece, over)
            durations = np.where(worst > 1.0 + 1e-9, durations * np.maximum(worst, 1.02), durations)
        else:
            durations = durations * max(ratio, 1.02)
    raise RuntimeError(f"time allocation did not meet the limits in {max_iter} iterations (start velocity "
                       f"{v0.tolist()} may exceed v_max={v_max})")
