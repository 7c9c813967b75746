"""Run a scenario with a policy and record the trajectory and its metrics.

The episode steps through :class:`~formation_env.envs.episode.Episodes`, the same pipeline as
every environment (costs computed once, the same checks), with no collision penalty: the
recorded player costs are the negated sum of the environments' rewards.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._validate import fits_in_memory, seed_value
from ..control.policy import OldSignalNames, PolicyStep, as_policy
from ..errors import InvalidArgumentError
from ..scenarios.registry import resolve_scenario
from ..sim.core import ACTION_SLACK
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


def simulate(scenario, policy, seed: int | None = 0, *, compiled: bool | None = None) -> SimulationResult:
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
    compiled : bool or None
        Run the episode as one compiled kernel (:mod:`formation_env.compiled`): None (default)
        where the policy offers a plan (:meth:`Policy.rollout_plan`: the reference with its
        smooth layer, Nash alone, the zero floor) and numba is installed, True to insist
        (refused, saying why, where it cannot), False to step the array code. Both give the
        same episode to rounding (``tests/test_compiled.py``).
    """
    return simulate_batch(scenario, policy, [seed_value("seed", seed)], compiled=compiled)[0]


def simulate_batch(scenario, policy, seeds: Sequence[int | None], *,
                   compiled: bool | None = None) -> list[SimulationResult]:
    """Simulate one episode per seed, all as one batch of the core: each equal to :func:`simulate`'s.

    The rows step together (one call of the policy for all of them, one step of the core);
    each row's result is bit for bit the one ``simulate`` records for its seed, policy and
    scenario (``tests/test_simulate_batch.py``), only faster.

    Parameters
    ----------
    scenario : str, Scenario, or a list or tuple of Scenario (one per seed)
        One scenario for every row, or each row's own: versions of one scenario that differ
        in their obstacles and initial noise only (:data:`~formation_env.sim.core.ROW_FIELDS`,
        e.g. the suite's perturbed seeds).
    policy : Policy, callable, or a list or tuple of Policy (one per seed)
        One policy acting on all rows at once (it must act on each row of a batch as on that
        row alone: the reference controller and the batched baselines do), or each row's own,
        called on its row alone (a policy drawing random numbers, one whose batch changes its
        arithmetic, or one built for each row's scenario).
    seeds : sequence of int or None
        One per row.
    compiled : bool or None
        As :func:`simulate`'s (a shared policy only: rows with policies of their own step the
        array code).

    Returns
    -------
    list of SimulationResult
        One per seed, in order. ``policy_seconds_per_step`` of a shared policy is its median
        call time divided by the number of rows; of a compiled episode, the kernel's whole time
        (policy, costs and dynamics) divided by steps and rows.
    """
    if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__len__"):
        raise InvalidArgumentError(f"seeds must be a sequence of seeds (one per episode), got {seeds!r}")
    seeds = [seed_value("seed", s) for s in seeds]
    B = len(seeds)
    if B == 0:
        raise InvalidArgumentError("seeds is empty: give at least one seed")
    if not isinstance(scenario, (list, tuple)):
        scenarios = [resolve_scenario(scenario)] * B
    else:
        scenarios = [resolve_scenario(x) for x in scenario]
        if len(scenarios) != B:
            raise InvalidArgumentError(f"scenario gives {len(scenarios)} scenarios for {B} seeds: give one "
                                       "scenario, or one per seed")
    sc = scenarios[0]
    N, m, S, K = sc.formation.n_vehicles, sc.formation.dim, sc.n_steps, sc.n_obstacle_slots
    fits_in_memory(f"simulate({sc.id!r}) of {B} episode(s) over {S:,} steps",
                   8 * B * S * (8 * N * m + 3 * K * m + 3 * N + N * (N + K)),
                   "shorten the scenario's duration, run fewer seeds at once, or step an environment "
                   "instead (it keeps no history)")
    if isinstance(policy, (list, tuple)):
        if len(policy) != B:
            raise InvalidArgumentError(f"policy gives {len(policy)} policies for {B} seeds: give one policy, "
                                       "or one per seed")
        policies = [as_policy(pol, row, "simulate") for pol, row in zip(policy, scenarios, strict=True)]
        shared = None
    else:
        shared = as_policy(policy, sc, "simulate")
        policies = [shared]
    plan = _plan(shared, compiled)
    ep = Episodes(sc, B, EnvOptions(collision_penalty=0.0, reference_info=False))
    ep.reset(seeds=seeds, scenarios=None if all(x is sc for x in scenarios) else scenarios)
    core = ep.core
    real = core.realized[0]
    f = real.formation
    N, m, S, K = f.n_vehicles, f.dim, core.max_episode_steps, core.K
    t = np.arange(S + 1) * real.dt
    p, v = np.zeros((S + 1, B, N, m)), np.zeros((S + 1, B, N, m))
    p_d, v_d = np.zeros((S + 1, B, N, m)), np.zeros((S + 1, B, N, m))
    obs_p, present = np.zeros((S + 1, B, K, m)), np.zeros((S + 1, B, K), bool)
    u, u_nom = np.zeros((S, B, N, m)), np.zeros((S, B, N, m))
    active, sat = np.zeros((S, B, N), bool), np.zeros((S, B, N), bool)
    tasks = None                                         # (S, B, N, T), T known at the first call
    costs, seconds = np.zeros((B, N)), np.zeros((S, B))
    for pol in policies:
        pol.reset()

    def record(k):
        p[k], v[k] = core.p, core.v
        pd, vd, _ = core.desired()
        p_d[k], v_d[k] = pd, vd
        op, _, pres = core.obstacles()
        obs_p[k], present[k] = op, pres

    if plan is not None:
        tasks = np.zeros((S, B, N, plan.task_count(N, K)), bool)
        _run_compiled(plan, shared, core, S, {"p": p, "v": v, "p_d": p_d, "v_d": v_d, "obs_p": obs_p,
                                              "present": present, "u": u, "u_nom": u_nom, "active": active,
                                              "sat": sat, "tasks": tasks, "costs": costs, "seconds": seconds})
    else:
        for k in range(S):
            record(k)
            state = ep.state()
            if shared is not None:
                t0 = time.perf_counter()
                out = shared.act(state)
                seconds[k] = (time.perf_counter() - t0) / B
            else:
                outs = []
                for b, pol in enumerate(policies):
                    t0 = time.perf_counter()
                    outs.append(pol.act(state[b:b + 1]))
                    seconds[k, b] = time.perf_counter() - t0
                out = _stack(outs)
            u_nom[k], active[k], sat[k] = out.u_nominal, out.safety_active, out.saturated
            flags = out.safety_active[:, :, None] if out.task_active is None else out.task_active
            if tasks is None:
                tasks = np.zeros((S,) + flags.shape, bool)
            tasks[k] = flags
            rewards, _, _ = ep.step(out.u, what=f"the policy's action at step {k}")   # checked: finite, within ±u_max
            u[k] = ep.infos["applied_action"]
            costs -= rewards                             # no collision penalty: the players' running costs
        record(S)
    results = []
    for b in range(B):
        real = core.realized[b]
        pol = policies[0 if shared is not None else b]
        radius = core.obs_radius[b].copy()
        d = pol.safety_radius(radius)
        row = [np.ascontiguousarray(x[:, b]) for x in (p, v, p_d, v_d, u, u_nom, active, sat, obs_p, present, tasks)]
        rp, rv, rpd, rvd, ru, run, ract, rsat, robs, rpres, rtasks = row
        metrics = compute_metrics(t=t, p=rp, u=ru, p_ref_leader=rpd[:, f.leader], formation=f,
                                  vehicle_radius=real.vehicle_radius, obs_p=robs, obs_r=radius,
                                  obs_present=rpres, safety_active=ract, saturated=rsat, dt=real.dt,
                                  task_active=rtasks)
        results.append(SimulationResult(real, t, rp, rv, rpd, rvd, ru, run, ract, rsat, robs, rpres, radius,
                                        None if d is None else np.asarray(d, float), metrics, costs[b].copy(),
                                        float(np.median(seconds[:, b])), str(pol.name), task_active=rtasks))
    return results


def _plan(policy, compiled: bool | None):
    """The compiled loop's plan for a shared ``policy``, or None to step the array code."""
    if compiled is not None and not isinstance(compiled, bool):
        raise InvalidArgumentError(f"compiled must be True, False or None (where possible), got {compiled!r}")
    if compiled is False:
        return None
    if policy is None:
        if compiled:
            raise InvalidArgumentError("compiled=True needs one policy shared by every row; rows with policies "
                                       "of their own step the array code (compiled=None)")
        return None
    if compiled is None and getattr(policy, "compiled", None) is False:
        return None                              # a policy asked to run its array code
    plan = policy.rollout_plan()
    if plan is None:
        if compiled:
            raise InvalidArgumentError(f"policy {policy.name!r} offers no compiled plan (its rollout_plan() is "
                                       "None: only the reference with its smooth layer, Nash alone and the zero "
                                       "floor have one); pass compiled=None or False")
        return None
    from ..compiled import jit

    return plan if jit.wanted(compiled, warn=True) else None


def _run_compiled(plan, policy, core, S: int, rec: dict) -> None:
    """Fill ``simulate_batch``'s arrays (``rec``, by their names there) from one compiled run of every row."""
    from ..compiled import rollout

    B, K = core.B, core.K
    d = policy.safety_radius(core.obs_radius)
    d = np.zeros((B, K)) if d is None else np.broadcast_to(np.asarray(d, float), (B, K))
    t0 = time.perf_counter()
    out = rollout.run(plan, core, S, d, rec)
    rec["seconds"][:] = (time.perf_counter() - t0) / (S * B)
    within = np.abs(rec["u"]) <= core.scenario.u_max * (1 + ACTION_SLACK)
    if not within.all():                                     # as the array loop checks every step
        k = int(np.flatnonzero(~within.reshape(S, -1).all(axis=1))[0])
        core.check_action(rec["u"][k], f"the policy's action at step {k}")
    p_tab, v_tab, _ = core._desired_table()
    rec["p_d"][:], rec["v_d"][:] = p_tab[:S + 1, None], v_tab[:S + 1, None]
    rec["obs_p"][:], rec["present"][:] = np.swapaxes(out["obs_p"], 0, 1), np.swapaxes(out["present"], 0, 1)


def _stack(steps: list[PolicyStep]) -> PolicyStep:
    """One batched PolicyStep of the single-row steps of each row's own policy."""
    kinds = {None if s.task_active is None else s.task_active.shape[1:] for s in steps}
    if len(kinds) > 1:
        raise InvalidArgumentError(f"the rows' policies report their safety tasks differently "
                                   f"({sorted(map(str, kinds))}): give the rows policies of one kind")
    cat = np.concatenate
    return PolicyStep(u=cat([s.u for s in steps]), u_nominal=cat([s.u_nominal for s in steps]),
                      safety_active=cat([s.safety_active for s in steps]), saturated=cat([s.saturated for s in steps]),
                      task_active=None if kinds == {None} else cat([s.task_active for s in steps]))
