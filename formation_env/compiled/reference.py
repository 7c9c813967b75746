"""One step of a plan's law, compiled: the command of every vehicle of one row (and of a batch).

The settings come as two arrays, ``fs`` and ``ints``, built by
:meth:`formation_env.control.policy.RolloutPlan.settings` (their order is written there and
in :func:`policy_row`'s first lines): the kernels import nothing from the control layer, so
the controllers can call them.

:func:`policy_row` is the law of :meth:`NashNSBBCPolicy._act
<formation_env.control.nash_nsb.NashNSBBCPolicy>` for one row (and the zero floor's), in
the array code's order: in leader mode the shaped reference through the smooth layer, the
Nash product ``ff - K e`` per axis, in ``"all"`` mode every vehicle through the smooth layer,
then saturation. The episode loop (:mod:`.rollout`) calls it every step; the reference's
``act`` calls :func:`policy_rows` for a batch of states. The memory (kept sides, and in
leader mode the shaped reference's offset) is the caller's: it goes in and comes out.
"""

from __future__ import annotations

import numpy as np

from .jit import jit
from .smooth_nsb import smooth_command


@jit
def policy_row(p, v, pd, vd, a_ref, obs_p, obs_v, present, d, side, dp, dv, gain, fs, ints, I, J,
               u, u_nash, act, sat, tasks):
    """One row's command: fills ``u``, ``u_nash`` (N, m), ``act``, ``sat`` (N,), ``tasks`` (N, T).

    ``side`` is the kept sides handed on from the last step ((N, K + V); (1, K) in leader
    mode, the reference's), ``dp``, ``dv`` (m,) the shaped reference's offset now (leader
    mode). Returns the new kept sides and, in leader mode, the shaped reference's
    acceleration offset ``da`` (m,) (zero otherwise).
    """
    N, m = p.shape
    mode, leader, broadcast, saturate = ints[0], ints[1], ints[2], ints[3]
    thesis, enclose, team_sides = ints[4] != 0, ints[5] != 0, ints[6] != 0
    kp_ref, u_max, k_p, k_d, min_slide, w_obs, w_veh, gap, vdist, pull = (
        fs[0], fs[1], fs[2], fs[3], fs[4], fs[5], fs[6], fs[7], fs[8], fs[10])
    newton = ints[7]
    da = np.zeros(m)
    act[:] = False
    sat[:] = False
    tasks[:, :] = False
    if mode == 0:                                          # the zero floor
        u[:, :] = 0.0
        u_nash[:, :] = 0.0
        return side, da
    ff = np.empty((N, m))
    if mode == 3:                                          # NSB shapes the formation's reference
        kd_ref = 2 * kp_ref ** 0.5
        a_nom = np.empty((1, m))
        p_r = np.empty((1, m))
        v_r = np.empty((1, m))
        for c in range(m):
            a_nom[0, c] = a_ref[c] - kp_ref * dp[c] - kd_ref * dv[c]
            p_r[0, c] = pd[leader, c] + dp[c]
            v_r[0, c] = vd[leader, c] + dv[c]
        a_r, act_r, side = smooth_command(p_r, v_r, a_nom, obs_p, obs_v, present, d, side, k_p, k_d, thesis,
                                          min_slide, w_obs, w_veh, enclose, gap, team_sides, -1.0, I[:0], J[:0], pull,
                                          newton)
        for c in range(m):
            da[c] = a_r[0, c] - a_ref[c]
        for i in range(N):
            for c in range(m):
                ff[i, c] = a_r[0, c] if (broadcast or i == leader) else a_ref[c]
        tasks[leader] = act_r[0]
        act[leader] = act_r[0].any()
    else:
        for i in range(N):
            ff[i] = a_ref
    e = np.empty((2 * N, m))
    for i in range(N):
        for c in range(m):
            e[2 * i, c] = (p[i, c] - pd[i, c]) - dp[c] if mode == 3 else p[i, c] - pd[i, c]
            e[2 * i + 1, c] = (v[i, c] - vd[i, c]) - dv[c] if mode == 3 else v[i, c] - vd[i, c]
    for i in range(N):                                     # u_nash = ff - K e, per axis
        for c in range(m):
            s = 0.0
            for j in range(2 * N):
                s += gain[i, j] * e[j, c]
            u_nash[i, c] = ff[i, c] - s
    if mode == 2:                                          # every vehicle through the smooth layer
        out, on, side = smooth_command(p, v, u_nash, obs_p, obs_v, present, d, side, k_p, k_d, thesis, min_slide,
                                       w_obs, w_veh, enclose, gap, team_sides, vdist, I, J, pull, newton)
        u[:, :] = out
        tasks[:, :] = on
        for i in range(N):
            act[i] = on[i].any()
    else:
        u[:, :] = u_nash
    if saturate:
        for i in range(N):
            for c in range(m):
                if abs(u[i, c]) > u_max:
                    sat[i] = True
                u[i, c] = min(max(u[i, c], -u_max), u_max)
    return side, da


@jit
def policy_rows(p, v, pd, vd, a_ref, obs_p, obs_v, present, d, side_in, dp, dv, gain, fs, ints, I, J,
                u, u_nash, act, sat, tasks, side_out, da):
    """:func:`policy_row` on every row of a batch (arrays with a leading B; ``side_out``, ``da`` filled)."""
    for b in range(p.shape[0]):
        side, da_b = policy_row(p[b], v[b], pd[b], vd[b], a_ref[b], obs_p[b], obs_v[b], present[b], d[b],
                                side_in[b], dp[b], dv[b], gain, fs, ints, I, J, u[b], u_nash[b], act[b], sat[b],
                                tasks[b])
        side_out[b] = side
        da[b] = da_b
