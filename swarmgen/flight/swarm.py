"""Swarm modes other than the rotating grid: independent paths and leader-follower.

Everything here is on the KINEMATIC clock tau (seconds; the quadrotor flies it slowed
by ``quadrotor.time_scale``, see :func:`swarmgen.flight.control.slot_reference`) and a
pure function of (config, seed, tau): any shard, worker or time slicing gets the same
references.  WORLD frame x east, y north, z up, metres.

``independent`` (:func:`independent_paths`): drone i, axis a flies
``x(tau) = c_a + sum_k A_ak sin(w_ak tau + phi_ak)`` (k < components), periods
2 pi / w uniform in ``period_range``, phases uniform in [0, 2 pi), amplitudes
proportional to uniform(0.2, 1) draws and summing to the half-extent of the region
(``region`` in x, y; ``altitude_range`` in z), so the path never leaves the box;
derivatives are the analytic ones.  Minimum separation by check-and-redraw: drones
are drawn in order from the seeded generator; a candidate is kept when, on samples
h apart over tau in [-1, duration + 1], (a) its distance to every drone already kept
is at least ``min_separation + 2 |jitter.position| + (V_i + V_j) h / 2`` and (b) its
horizontal speed is at least ``min_speed``.  V_i = |(sum_k A_ak w_ak)_a| bounds drone
i's speed, so the distance of a pair changes by at most (V_i + V_j) h / 2 between
two samples: (a) guarantees the separation at every tau in the window, with the
position jitter of the kinematic mode on top.  h = 0.1 max(min_separation, 1 m) /
V_max with V_max the bound over any draw.  1000 rejected draws of one drone raise
SwarmgenError.

``leader_follower`` (:func:`leader_follower`): drone 0 flies the centre path p(tau)
of ``path`` (:mod:`swarmgen.flight.path`), heading psi = atan2(p'_y, p'_x).  Follower i
(row r, column c of the formation grid) has the slot s_i = (-r spacing[1],
-c spacing[0]) (forward, left) in the leader's heading frame, target
q_i(tau) = p(tau) + Rz(psi(tau)) s_i, and the reference the first-order lag
``lag r_i' + r_i = q_i`` gives after flying forever:

    r_i(tau) = int_0^inf exp(-u) q_i(tau - lag u) du = P(tau) + M(tau) s_i

(linear in s_i), P the lagged path and M = [[C, -S], [S, C]] with C + i S the lagged
heading vector exp(i psi).  P is closed form (each sinusoid of the path through the
lag, :func:`path_derivatives`); exp(i psi) is periodic with the path's period, so
C + i S is its Fourier series (FFT of HEADING_SAMPLES samples per period, harmonic k
times 1 / (1 + i omega_k lag); the coefficients fall below 1e-16 well before the
Nyquist limit on the default path), evaluated at any tau, derivatives by i omega_k:
no history, no quadrature error (tested against an ODE solver).  The followers' yaw
is the lagged heading atan2(S, C).  Since r_i - r_j = M (s_i - s_j),
followers keep the grid's shape, scaled by |(C, S)| <= 1 (it shrinks in tight
turns); :func:`leader_follower` raises SwarmgenError when any pair of references,
the leader included, comes closer than ``min_separation`` (dense samples over the
flight).  Unlike ``independent``, this check is on the references: the kinematic
mode's position jitter (up to |jitter.position| per drone, as in the grid) and the
quadrotor's tracking error come on top.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import SwarmgenError
from ..config.base import to_json
from ..config.trajectory import TrajectoryConfig
from .formation import grid_index, grid_shape

MAX_DRAWS = 1000          # candidate paths per drone before giving up
_CACHE: dict = {}


def swarm_rng(seed: int) -> np.random.Generator:
    """The swarm paths' generator of a flight seed (third child of SeedSequence(seed);
    the first two are the quadrotor flight's wind and sensors)."""
    return np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(3)[2])


def _heading(v: np.ndarray, a: np.ndarray):
    """Horizontal heading atan2(vy, vx) (...,) rad and its rate (vx ay - vy ax) / (vx^2 +
    vy^2) rad/s, from velocity and acceleration (..., 3)."""
    v2 = np.maximum(v[..., 0] ** 2 + v[..., 1] ** 2, 1e-12)
    return np.arctan2(v[..., 1], v[..., 0]), (v[..., 0] * a[..., 1] - v[..., 1] * a[..., 0]) / v2


@dataclass(frozen=True, eq=False)
class IndependentPaths:
    """Per-drone sums of sinusoids (module docstring).

    centre : (N, 3) m ; amplitude, omega, phase : (N, 3, K) m, rad/s, rad
    """

    centre: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray

    def derivative(self, tau, order: int) -> np.ndarray:
        """d^order/dtau^order of the positions at ``tau`` (T,) s -> (T, N, 3)."""
        tau = np.asarray(tau, np.float64)
        f = (np.sin, np.cos, lambda x: -np.sin(x), lambda x: -np.cos(x))[order % 4]
        scale = self.amplitude * self.omega ** order
        out = np.empty((tau.size,) + self.centre.shape)
        for i in range(0, tau.size, 1024):                                # (chunk, N, 3, K) at a time
            arg = tau[i:i + 1024, None, None, None] * self.omega + self.phase
            out[i:i + 1024] = np.sum(scale * f(arg), -1)
        return out + self.centre if order == 0 else out

    def speed_bound(self) -> np.ndarray:
        """(N,) m/s: sqrt(sum_a (sum_k |A| w)^2), an upper bound on each drone's speed."""
        return np.linalg.norm(np.sum(np.abs(self.amplitude) * self.omega, -1), axis=-1)


def _check_window(cfg: TrajectoryConfig, step: float) -> np.ndarray:
    return np.arange(-1.0, cfg.duration + 1.0 + step, step)


def independent_paths(cfg: TrajectoryConfig, seed: int) -> IndependentPaths:
    """Draw the ``independent`` paths of ``cfg.drones`` drones from ``seed`` (module
    docstring; cached per process).  Raises SwarmgenError if a drone cannot be placed."""
    sw = cfg.swarm
    key = ("independent", to_json(sw), to_json(cfg.jitter), cfg.drones, cfg.duration, int(seed))
    if key in _CACHE:
        return _CACHE[key]
    rng = swarm_rng(seed)
    x0, y0, x1, y1 = sw.region
    lo, hi = sw.altitude_range
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, (lo + hi) / 2])
    half = np.array([(x1 - x0) / 2, (y1 - y0) / 2, (hi - lo) / 2])
    K = sw.components
    v_max = 2.0 * np.pi / sw.period_range[0] * float(np.linalg.norm(half))
    step = 0.1 * max(sw.min_separation, 1.0) / max(v_max, 1e-9)
    tau = _check_window(cfg, step)
    jitter = 2.0 * float(np.linalg.norm(cfg.jitter.position))
    kept_pos, kept_v = [], []
    amp, om, ph = (np.empty((cfg.drones, 3, K)) for _ in range(3))
    for i in range(cfg.drones):
        P = np.stack(kept_pos, 1) if kept_pos else None                               # (T, i, 3)
        for _ in range(MAX_DRAWS):
            u = rng.uniform(0.2, 1.0, (3, K))
            period = rng.uniform(sw.period_range[0], sw.period_range[1], (3, K))
            phase = rng.uniform(0.0, 2.0 * np.pi, (3, K))
            cand = IndependentPaths(centre[None], (half[:, None] * u / u.sum(1, keepdims=True))[None],
                                    (2.0 * np.pi / period)[None], phase[None])
            vel = cand.derivative(tau, 1)[:, 0]
            if sw.min_speed > 0 and np.min(np.hypot(vel[:, 0], vel[:, 1])) < sw.min_speed:
                continue
            p = cand.derivative(tau, 0)[:, 0]                                     # (T, 3)
            Vi = float(cand.speed_bound()[0])
            if P is not None:
                d = np.sqrt(np.min(np.sum((P - p[:, None]) ** 2, -1), 0))         # (i,)
                need = sw.min_separation + jitter + (Vi + np.asarray(kept_v)) * step / 2.0
                if np.any(d < need):
                    continue
            break
        else:
            raise SwarmgenError(
                f"swarm.independent: drone {i} found no path keeping {sw.min_separation:g} m from the "
                f"{i} others (horizontal speed >= {sw.min_speed:g} m/s) in {MAX_DRAWS} draws; enlarge "
                "swarm.region or swarm.altitude_range, or lower drones or swarm.min_separation")
        kept_pos.append(p)
        kept_v.append(Vi)
        amp[i], om[i], ph[i] = cand.amplitude[0], cand.omega[0], cand.phase[0]
    out = IndependentPaths(np.repeat(centre[None], cfg.drones, 0), amp, om, ph)
    if len(_CACHE) > 8:
        _CACHE.clear()
    _CACHE[key] = out
    return out


def path_derivatives(tau, p, lag: float = 0.0) -> tuple[np.ndarray, ...]:
    """Centre path of ``p`` (PathConfig) and its first two derivatives at ``tau``
    (...,) s: three (..., 3) arrays, m, m/s, m/s^2 (the formula of
    :mod:`swarmgen.flight.path`).  ``lag`` > 0: the same of the path passed through the
    first-order lag ``lag r' + r = path`` (exact: each sinusoid A sin(w tau + phi)
    becomes A / sqrt(1 + (w lag)^2) sin(w tau + phi - atan(w lag)))."""
    tau = np.asarray(tau, np.float64)
    A = np.asarray(p.amplitude, np.float64)
    w = 2.0 * np.pi * np.asarray(p.freq, np.float64) / p.period
    wz = 2.0 * np.pi / p.altitude_period
    arg = tau[..., None] * w + np.asarray(p.phase, np.float64)
    az = wz * tau
    Az = p.altitude_amplitude
    if lag:
        A, Az = A / np.sqrt(1.0 + (w * lag) ** 2), Az / np.sqrt(1.0 + (wz * lag) ** 2)
        arg, az = arg - np.arctan(w * lag), az - np.arctan(wz * lag)
    out = []
    for n, f in enumerate((np.sin, np.cos, np.sin)):
        sign = (1.0, 1.0, -1.0)[n]
        xy = sign * A * w ** n * f(arg)
        z = sign * Az * wz ** n * f(az) + (p.altitude if n == 0 else 0.0)
        out.append(np.concatenate([xy, z[..., None]], -1))
    return tuple(out)


def follower_slots(cfg: TrajectoryConfig) -> np.ndarray:
    """(N, 2) m: (forward, left) slot of each drone in the leader's heading frame;
    drone i at row r, column c of the formation grid: (-r spacing[1], -c spacing[0])."""
    fc = cfg.formation
    rc = grid_index(cfg.drones, *grid_shape(cfg.drones, fc.rows, fc.cols)).astype(np.float64)
    return np.stack([-rc[:, 0] * fc.spacing[1], -rc[:, 1] * fc.spacing[0]], -1)


HEADING_SAMPLES = 4096    # samples of the leader's heading per path period (Fourier series)


def _heading_series(cfg: TrajectoryConfig) -> tuple[np.ndarray, np.ndarray]:
    """Fourier series of the lagged heading vector: (omega (K,) rad/s, coefficients (K,)
    complex) with C + i S = sum_k c_k exp(i omega_k tau).  The leader's heading vector
    exp(i psi) is periodic with the path's period (integer frequencies), sampled
    HEADING_SAMPLES times per period; the lag multiplies harmonic k by
    1 / (1 + i omega_k lag); harmonics below 1e-16 of the largest are dropped."""
    p = cfg.path
    key = ("heading", to_json(p), cfg.swarm.lag)
    if key not in _CACHE:
        s = np.arange(HEADING_SAMPLES) * (p.period / HEADING_SAMPLES)
        v = path_derivatives(s, p)[1]
        c = np.fft.fft(np.exp(1j * np.arctan2(v[:, 1], v[:, 0]))) / HEADING_SAMPLES
        omega = 2.0 * np.pi * np.fft.fftfreq(HEADING_SAMPLES, p.period / HEADING_SAMPLES)
        c = c / (1.0 + 1j * omega * cfg.swarm.lag)
        keep = np.abs(c) > 1e-16 * np.abs(c).max()
        _CACHE[key] = (omega[keep], c[keep])
    return _CACHE[key]


def _lagged(tau: np.ndarray, cfg: TrajectoryConfig) -> dict:
    """The lagged leader at ``tau`` (T,): P, P', P'' (T, 3) (closed form) and the
    lagged heading vector (C, S) with its first two derivatives (T, 2)."""
    tau = np.asarray(tau, np.float64)
    P, P1, P2 = path_derivatives(tau, cfg.path, cfg.swarm.lag)
    omega, c = _heading_series(cfg)
    Z = np.empty((3, tau.size), np.complex128)
    for i in range(0, tau.size, 2048):                      # (chunk, K) at a time
        e = np.exp(1j * np.outer(tau[i:i + 2048], omega)) * c
        Z[0, i:i + 2048] = e.sum(1)
        Z[1, i:i + 2048] = e @ (1j * omega)
        Z[2, i:i + 2048] = e @ (-(omega ** 2))
    cs = lambda z: np.stack([z.real, z.imag], -1)
    return {"P": P, "P1": P1, "P2": P2, "CS": cs(Z[0]), "CS1": cs(Z[1]), "CS2": cs(Z[2])}


def _rotate(cs: np.ndarray, slots: np.ndarray) -> np.ndarray:
    """[[C, -S], [S, C]] (T, 2) applied to slots (N, 2) -> (T, N, 2)."""
    C, S = cs[:, None, 0], cs[:, None, 1]
    return np.stack([C * slots[:, 0] - S * slots[:, 1], S * slots[:, 0] + C * slots[:, 1]], -1)


def _leader_follower_raw(tau: np.ndarray, cfg: TrajectoryConfig) -> dict:
    tau = np.asarray(tau, np.float64)
    N = cfg.drones
    slots = follower_slots(cfg)
    L = _lagged(tau, cfg)
    out = {}
    for name, P, CS in (("position", "P", "CS"), ("velocity", "P1", "CS1"), ("acceleration", "P2", "CS2")):
        x = np.repeat(L[P][:, None], N, 1)
        x[..., :2] += _rotate(L[CS], slots)
        out[name] = x
    p, v, a = path_derivatives(tau, cfg.path)
    out["position"][:, 0], out["velocity"][:, 0], out["acceleration"][:, 0] = p, v, a
    psi, rate = _heading(v, a)
    C, S = L["CS"][:, 0], L["CS"][:, 1]
    yaw = np.repeat(np.arctan2(S, C)[:, None], N, 1)
    yaw_rate = np.repeat(((C * L["CS1"][:, 1] - S * L["CS1"][:, 0]) / np.maximum(C * C + S * S, 1e-12))[:, None],
                         N, 1)
    yaw[:, 0], yaw_rate[:, 0] = psi, rate
    out["yaw"], out["yaw_rate"], out["scale"] = yaw, yaw_rate, np.hypot(C, S)
    return out


def leader_follower(tau, cfg: TrajectoryConfig) -> dict:
    """The ``leader_follower`` references at ``tau`` (T,) s (module docstring), after
    checking the separation of the whole flight once per process (SwarmgenError)."""
    key = ("leader_follower", to_json(cfg.path), to_json(cfg.formation), to_json(cfg.swarm), cfg.drones,
           cfg.duration)
    if key not in _CACHE:
        _CACHE[key] = leader_follower_separation(cfg)
        if _CACHE[key] < cfg.swarm.min_separation:
            d = _CACHE.pop(key)
            raise SwarmgenError(
                f"swarm.leader_follower: two drones come within {d:.2f} m (< min_separation "
                f"{cfg.swarm.min_separation:g} m) as the formation lags through turns; lower swarm.lag, "
                "widen formation.spacing or lower swarm.min_separation")
    out = _leader_follower_raw(tau, cfg)
    out.pop("scale")
    return out


def leader_follower_separation(cfg: TrajectoryConfig, step: float = 0.01) -> float:
    """Smallest distance (m) between any two drones of the ``leader_follower`` formation
    over tau in [-1, duration + 1] sampled ``step`` s apart (followers: exactly
    min |(C, S)| times the smallest slot distance; the leader: sampled, less the most
    its distance can change within step / 2)."""
    tau = _check_window(cfg, step)
    r = _leader_follower_raw(tau, cfg)
    slots = follower_slots(cfg)[1:]
    best = np.inf
    if len(slots) >= 2:
        d = np.linalg.norm(slots[:, None] - slots[None], axis=-1)
        best = float(r["scale"].min() * d[np.triu_indices(len(slots), 1)].min())
    if len(slots) >= 1:
        rel = r["position"][:, 1:] - r["position"][:, :1]
        vrel = r["velocity"][:, 1:] - r["velocity"][:, :1]
        d = np.linalg.norm(rel, axis=-1)
        best = min(best, float(d.min() - np.linalg.norm(vrel, axis=-1).max() * step / 2.0))
    return best


def swarm_reference(tau, cfg: TrajectoryConfig, seed: int | None = None) -> dict:
    """References of the non-grid swarm modes at kinematic times ``tau`` (T,) s.

    Returns dict of float64: ``position``, ``velocity``, ``acceleration`` (T, N, 3) m,
    m/s, m/s^2, world; ``yaw`` (T, N) rad (atan2, NOT unwrapped) and ``yaw_rate``
    (T, N) rad/s.  ``seed`` (the flight seed) is needed by ``independent``.
    """
    tau = np.asarray(tau, np.float64)
    mode = cfg.swarm.mode
    if mode == "leader_follower":
        return leader_follower(tau, cfg)
    if mode != "independent":
        raise ValueError(f"swarm_reference: mode {mode!r} has no reference here (the grid is plan/control's)")
    if seed is None:
        raise ValueError("swarm_reference: independent paths need the flight seed")
    paths = independent_paths(cfg, seed)
    pos, vel, acc = (paths.derivative(tau, n) for n in range(3))
    yaw, rate = _heading(vel, acc)
    return {"position": pos, "velocity": vel, "acceleration": acc, "yaw": yaw, "yaw_rate": rate}
