"""Whole episodes in one compiled kernel: the reference controller's loop, recorded.

A policy that can be written as the kernel's law returns a :class:`RolloutPlan` from
:meth:`~formation_env.Policy.rollout_plan`: the reference controller in every mode whose
obstacle layer is the smooth one (``avoid`` = "all", "leader" or "none"), and the zero
floor. :func:`formation_env.simulate_batch` then hands the episode to :func:`run`, which
fills the arrays its array loop would have recorded (the state before every step, the
commands, the flags, the tasks, the players' costs) and the controller's memory at every
step. The step is the array code's, in its order: the state the policy sees, its command,
saturation, the running costs of the state the command is taken in, the zero-order-hold
step (:mod:`formation_env.sim.dynamics`).
"""

from __future__ import annotations

import numpy as np

from .costs import edge_terms, formation_term
from .jit import announce_compile, jit
from .reference import policy_row


def run(plan, core, steps: int, safety_radius: np.ndarray, rec: dict) -> dict:
    """Run ``steps`` steps of every row of a freshly reset ``core`` under ``plan``.

    ``safety_radius`` (B, K) is the policy's ``d`` of every row's obstacles; ``rec`` holds the
    arrays to fill, as :func:`formation_env.simulate_batch` lays them out: ``p``, ``v``
    (S+1, B, N, m), ``u``, ``u_nom`` (S, B, N, m), ``active``, ``sat`` (S, B, N), ``tasks``
    (S, B, N, T) and ``costs`` (B, N). Returns the controller's memory at every step:
    ``side`` (S, B, N', T') the kept sides it hands to the next step (N' = 1 in leader
    mode: the reference's), ``offset`` (S, B, 2, m) the shaped reference's offset ``[dp, dv]``
    from the nominal one (leader mode; zero otherwise), and the obstacles the policy saw,
    ``obs_p`` (B, S+1, K, m) and ``present`` (B, S+1, K).
    """
    sc = core.scenario
    B, N, m, K = core.B, core.N, core.m, core.K
    p_tab, v_tab, a_tab = core._desired_table()
    t = np.arange(steps + 1) * sc.dt                         # the core's steps * dt
    obs_p, present = core.obstacle_table(steps)
    edges = core._edges
    fs, ints = plan.settings(sc)
    I, J = np.triu_indices(N, 1)
    side = np.zeros((steps, B, 1 if plan.mode == "leader" else N, plan.task_count(N, K)))
    offset = np.zeros((steps, B, 2, m))
    announce_compile(_episodes)
    _episodes(core.p.copy(), core.v.copy(), p_tab, v_tab, a_tab, obs_p, core.obs_velocity, present,
              np.ascontiguousarray(safety_radius, dtype=float), np.ascontiguousarray(plan.gain, dtype=float), t,
              float(sc.dt), fs, ints.astype(np.int64), edges.incident.astype(np.int64), edges.lam,
              edges.heads.astype(np.int64), edges.tails.astype(np.int64), I.astype(np.int64), J.astype(np.int64),
              rec["p"], rec["v"], rec["u"], rec["u_nom"], rec["active"], rec["sat"], rec["tasks"], rec["costs"],
              side, offset)
    return {"side": side, "offset": offset, "obs_p": obs_p, "present": present}


@jit
def _episodes(p0, v0, p_tab, v_tab, a_tab, obs_p, obs_v, present, d, gain, t, dt, fs, ints, incident, lam,
              heads, tails, I, J, p_h, v_h, u_h, un_h, act_h, sat_h, task_h, costs, side_h, offset_h):
    """Every row's episode (the arrays as :func:`run` describes them)."""
    B, N, m = p0.shape
    S = u_h.shape[0]
    K = obs_p.shape[2]
    mode, leader, r_ctrl = ints[0], ints[1], fs[9]
    deg = incident.shape[1] - 1
    q = lam.shape[0] - 2
    half = 0.5 * dt * dt
    gain_t, acc = np.ascontiguousarray(gain.T), np.empty((m, N))
    for b in range(B):
        p = p0[b].copy()
        v = v0[b].copy()
        side = np.zeros((N, side_h.shape[3])) if mode != 3 else np.zeros((1, K))
        dp = np.zeros(m)
        dv = np.zeros(m)
        da = np.zeros(m)
        err = np.empty((N, 2 * m))
        per = np.empty(q + 2)
        u = np.zeros((N, m))
        for k in range(S):
            p_h[k, b] = p
            v_h[k, b] = v
            pd, vd = p_tab[k], v_tab[k]
            # ---------------------------------------------------------------- the policy
            if mode == 3 and k > 0:                         # the shaped reference, one step on
                h = t[k] - t[k - 1]
                for c in range(m):
                    dp[c], dv[c] = dp[c] + h * dv[c] + (0.5 * h * h) * da[c], dv[c] + h * da[c]
            policy_row(p, v, pd, vd, a_tab[k], obs_p[b, k], obs_v[b], present[b, k], d[b], side, dp, dv, gain_t, fs,
                       ints, I, J, u, un_h[k, b], act_h[k, b], sat_h[k, b], task_h[k, b], side, da, acc)
            if mode >= 2:
                side_h[k, b] = side
            offset_h[k, b, 0] = dp
            offset_h[k, b, 1] = dv
            u_h[k, b] = u
            # ---------------------------------------------------------------- the running costs
            for i in range(N):
                for c in range(m):
                    err[i, c] = p[i, c] - pd[i, c]
                    err[i, m + c] = v[i, c] - vd[i, c]
            edge_terms(err, heads, tails, leader, lam, per)
            for i in range(N):
                formation = formation_term(per, incident, i)
                control = u[i, 0] * u[i, 0]
                for c in range(1, m):
                    control = control + u[i, c] * u[i, c]
                costs[b, i] = costs[b, i] + ((dt * formation + dt * per[incident[i, deg]]) + dt * (r_ctrl * control))
            # ---------------------------------------------------------------- the step
            for i in range(N):
                for c in range(m):
                    p[i, c] = p[i, c] + dt * v[i, c] + half * u[i, c]
                    v[i, c] = v[i, c] + dt * u[i, c]
        p_h[S, b] = p
        v_h[S, b] = v
