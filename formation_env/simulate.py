"""Run a scenario with a policy and record the trajectory and its metrics."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .core import BatchCore
from .errors import ShapeError
from .metrics import compute_metrics
from .scenarios import Scenario


@dataclass(frozen=True)
class SimulationResult:
    """A recorded episode (S steps, S+1 samples).

    Attributes
    ----------
    scenario : Scenario (with its random parts drawn)
    t : (S+1,) [s]; p, v, p_d, v_d : (S+1, N, m); u, u_nash : (S, N, m)
    nsb_active, saturated : (S, N) bool
    obs_p : (S+1, K, m); obs_present : (S+1, K) bool; obs_r : (K,)
    metrics : dict of float (see :mod:`formation_env.metrics`)
    player_costs : (N,) each player's accumulated game cost
        ``J_i = sum_k dt (e_k^T G_i e_k + u_i,k^T R_ii u_i,k)`` over the episode: the running
        cost of thesis eq. 14/18 that the environments' rewards are the negation of
        (without collision penalties)
    policy_seconds_per_step : float, the policy's median wall time per call [s]
    avoid : str (the policy's ``avoid`` attribute, or "" if it has none)
    """

    scenario: Scenario
    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    p_d: np.ndarray
    v_d: np.ndarray
    u: np.ndarray
    u_nash: np.ndarray
    nsb_active: np.ndarray
    saturated: np.ndarray
    obs_p: np.ndarray
    obs_present: np.ndarray
    obs_r: np.ndarray
    metrics: dict
    player_costs: np.ndarray
    policy_seconds_per_step: float
    avoid: str = ""


def simulate(scenario: Scenario, policy, seed: int | None = 0) -> SimulationResult:
    """Simulate one episode of ``scenario`` under ``policy``.

    Parameters
    ----------
    scenario : Scenario
    policy : callable
        Maps a global state (B, state_dim) to accelerations (B, N, m). If it has ``act``
        (like :class:`~formation_env.NashNSBBCPolicy`), its Nash command and which task is
        in charge are recorded too; if it has ``reset``, it is called first.
    seed : int or None
        Seeds the episode's random parts (random obstacles, initial noise).
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    if not callable(policy):
        raise TypeError(f"policy must be callable, got {type(policy).__name__}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
        raise TypeError(f"seed must be an int or None, got {seed!r}")
    core = BatchCore(scenario, 1)
    core.reset(seeds=[seed])
    sc = core.realized[0]
    f = sc.formation
    N, m, S, K = f.n_vehicles, f.dim, core.max_episode_steps, core.K
    t = np.arange(S + 1) * sc.dt
    p, v = np.zeros((S + 1, N, m)), np.zeros((S + 1, N, m))
    p_d, v_d = np.zeros((S + 1, N, m)), np.zeros((S + 1, N, m))
    obs_p, present = np.zeros((S + 1, K, m)), np.zeros((S + 1, K), bool)
    u, u_nash = np.zeros((S, N, m)), np.zeros((S, N, m))
    active, sat = np.zeros((S, N), bool), np.zeros((S, N), bool)
    costs, seconds = np.zeros(N), np.zeros(S)
    if hasattr(policy, "reset"):
        policy.reset()

    def record(k):
        p[k], v[k] = core.p[0], core.v[0]
        pd, vd, _ = core.desired()
        p_d[k], v_d[k] = pd[0], vd[0]
        op, _, pres = core.obstacles()
        obs_p[k], present[k] = op[0], pres[0]

    for k in range(S):
        record(k)
        state = core.state()
        t0 = time.perf_counter()
        if hasattr(policy, "act"):
            out = policy.act(state)
            seconds[k] = time.perf_counter() - t0
            uk, u_nash[k], active[k], sat[k] = out.u[0], out.u_nash[0], out.nsb_active[0], out.saturated[0]
        else:
            raw = np.asarray(policy(state), dtype=float)
            seconds[k] = time.perf_counter() - t0
            if raw.size != N * m:
                raise ShapeError(f"the policy must return {N * m} accelerations, shaped "
                                 f"(1, {N}, {m}); got shape {raw.shape}")
            uk = raw.reshape(N, m)
            u_nash[k] = uk
        uk = core.check_action(uk[None], f"the policy's action at step {k}")[0]   # finite, within ±u_max
        u[k] = uk
        run = core.running_costs(uk[None])
        costs += sc.dt * (run["formation"][0] + run["tracking"][0] + run["control"][0])
        core.step(uk[None])
    record(S)
    radius = core.obs_radius[0].copy()
    metrics = compute_metrics(t=t, p=p, u=u, p_ref_leader=p_d[:, f.leader], formation=f,
                              vehicle_radius=sc.vehicle_radius, obs_p=obs_p, obs_r=radius,
                              obs_present=present, nsb_active=active, saturated=sat, dt=sc.dt)
    return SimulationResult(sc, t, p, v, p_d, v_d, u, u_nash, active, sat, obs_p, present,
                            radius, metrics, costs, float(np.median(seconds)),
                            str(getattr(policy, "avoid", "")))

