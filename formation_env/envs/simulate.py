"""Run a scenario with a policy and record the trajectory and its metrics.

The episode steps through :class:`~formation_env.envs.episode.Episodes`, the same pipeline as
every environment (costs computed once, the same checks), with no collision penalty: the
recorded player costs are the negated sum of the environments' rewards.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .._validate import fits_in_memory, seed_value
from ..control.policy import OldSignalNames, as_policy
from ..scenarios.registry import resolve_scenario
from ..sim.metrics import compute_metrics
from ..sim.scenario import Scenario
from .episode import Episodes
from .options import EnvOptions


@dataclass(frozen=True)
class SimulationResult(OldSignalNames):
    """A recorded episode (S steps, S+1 samples).

    Attributes
    ----------
    scenario : Scenario (with its random parts drawn)
    t : (S+1,) [s]; p, v, p_d, v_d : (S+1, N, m)
    u, u_nominal : (S, N, m) the applied command and the policy's nominal one (:class:`PolicyStep`)
    safety_active, saturated : (S, N) bool
    obs_p : (S+1, K, m); obs_present : (S+1, K) bool; obs_r : (K,)
    safety_radius : (K,) or None
        The policy's safety radius of every obstacle (:meth:`Policy.safety_radius`).
    metrics : dict of float (see :mod:`formation_env.sim.metrics`)
    player_costs : (N,) each player's accumulated game cost
        ``J_i = sum_k dt (e_k^T G_i e_k + u_i,k^T R_ii u_i,k)`` over the episode: the running
        cost of thesis eq. 14/18 that the environments' rewards are the negation of
        (without collision penalties)
    policy_seconds_per_step : float, the policy's median wall time per call [s]
    policy : str, the policy's ``name`` (its registry label when made by ``make_policy``)
    task_active : (S, N, T) bool
        Which of each vehicle's safety tasks were in charge (:attr:`PolicyStep.task_active`;
        ``safety_active[..., None]`` for a policy without tasks).
    """

    scenario: Scenario
    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    p_d: np.ndarray
    v_d: np.ndarray
    u: np.ndarray
    u_nominal: np.ndarray
    safety_active: np.ndarray
    saturated: np.ndarray
    obs_p: np.ndarray
    obs_present: np.ndarray
    obs_r: np.ndarray
    safety_radius: np.ndarray | None
    metrics: dict
    player_costs: np.ndarray
    policy_seconds_per_step: float
    policy: str = ""
    task_active: np.ndarray | None = None


def simulate(scenario, policy, seed: int | None = 0) -> SimulationResult:
    """Simulate one episode of ``scenario`` under ``policy``.

    Parameters
    ----------
    scenario : str or Scenario
        A registered ID or a Scenario.
    policy : Policy or callable
        A :class:`~formation_env.Policy` built for this scenario (its nominal command and
        safety flags are recorded too), or a function mapping states ``(B, state_dim)`` to
        accelerations ``(B, N, m)``. Its ``reset`` is called first.
    seed : int or None
        Seeds the episode's random parts (random obstacles, initial noise).
    """
    sc = resolve_scenario(scenario)
    seed = seed_value("seed", seed)
    N, m, S, K = sc.formation.n_vehicles, sc.formation.dim, sc.n_steps, sc.n_obstacle_slots
    fits_in_memory(f"simulate({sc.id!r}) over {S:,} steps", 8 * S * (8 * N * m + 3 * K * m + 3 * N + N * (N + K)),
                   "shorten the scenario's duration, or step an environment instead (it keeps no history)")
    policy = as_policy(policy, sc, "simulate")
    ep = Episodes(sc, 1, EnvOptions(collision_penalty=0.0, reference_info=False))
    ep.reset(seeds=[seed])
    core = ep.core
    real = core.realized[0]
    f = real.formation
    N, m, S, K = f.n_vehicles, f.dim, core.max_episode_steps, core.K
    t = np.arange(S + 1) * real.dt
    p, v = np.zeros((S + 1, N, m)), np.zeros((S + 1, N, m))
    p_d, v_d = np.zeros((S + 1, N, m)), np.zeros((S + 1, N, m))
    obs_p, present = np.zeros((S + 1, K, m)), np.zeros((S + 1, K), bool)
    u, u_nom = np.zeros((S, N, m)), np.zeros((S, N, m))
    active, sat = np.zeros((S, N), bool), np.zeros((S, N), bool)
    tasks = None                                         # (S, N, T), T known at the first call
    costs, seconds = np.zeros(N), np.zeros(S)
    policy.reset()

    def record(k):
        p[k], v[k] = core.p[0], core.v[0]
        pd, vd, _ = core.desired()
        p_d[k], v_d[k] = pd[0], vd[0]
        op, _, pres = core.obstacles()
        obs_p[k], present[k] = op[0], pres[0]

    for k in range(S):
        record(k)
        state = ep.state()
        t0 = time.perf_counter()
        out = policy.act(state)
        seconds[k] = time.perf_counter() - t0
        u_nom[k], active[k], sat[k] = out.u_nominal[0], out.safety_active[0], out.saturated[0]
        flags = out.safety_active[:, :, None] if out.task_active is None else out.task_active
        if tasks is None:
            tasks = np.zeros((S,) + flags.shape[1:], bool)
        tasks[k] = flags[0]
        rewards, _, _ = ep.step(out.u, what=f"the policy's action at step {k}")   # checked: finite, within ±u_max
        u[k] = ep.infos["applied_action"][0]
        costs -= rewards[0]                              # no collision penalty: the players' running costs
    record(S)
    radius = core.obs_radius[0].copy()
    d = policy.safety_radius(radius)
    metrics = compute_metrics(t=t, p=p, u=u, p_ref_leader=p_d[:, f.leader], formation=f,
                              vehicle_radius=real.vehicle_radius, obs_p=obs_p, obs_r=radius,
                              obs_present=present, safety_active=active, saturated=sat, dt=real.dt,
                              task_active=tasks)
    return SimulationResult(real, t, p, v, p_d, v_d, u, u_nom, active, sat, obs_p, present, radius,
                            None if d is None else np.asarray(d, float), metrics, costs,
                            float(np.median(seconds)), str(policy.name), task_active=tasks)
