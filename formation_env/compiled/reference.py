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
``act`` calls :func:`policy_rows` for a batch of packed states. The memory (kept sides, and in
leader mode the shaped reference's offset) is the caller's: it goes in, and the new one is
written to the caller's arrays, like every output (a row allocates nothing unless its smooth
layer has a task near: :func:`~.smooth_nsb.smooth_command`'s screen).
"""

from __future__ import annotations

import numpy as np

from .jit import jit
from .smooth_nsb import smooth_command


@jit(inline=True)
def _error_product(p, v, pd, vd, dp, dv, shaped, gain_t, acc, out):
    """``out = K e`` per axis (N, m), ``e`` the errors to the slots (less the shaped offset).

    The sum over j runs in the stacked product's order (j = 0, 1, ..., 2N - 1: vehicle j's
    position error, then its velocity error) for every (i, c), whatever the loop nest. The gain
    comes transposed, ``gain_t`` (2N, N), and the sums build in ``acc`` (m, N): the innermost
    loop, over i, then reads and writes contiguous memory, which the compiler vectorises (the
    same operations in the same order for each (i, c): the same bits).
    """
    N, m = p.shape
    acc[:, :] = 0.0
    for j in range(N):
        for c in range(m):
            ep = (p[j, c] - pd[j, c]) - dp[c] if shaped else p[j, c] - pd[j, c]
            ev = (v[j, c] - vd[j, c]) - dv[c] if shaped else v[j, c] - vd[j, c]
            for i in range(N):
                acc[c, i] += gain_t[2 * j, i] * ep
                acc[c, i] += gain_t[2 * j + 1, i] * ev
    for i in range(N):
        for c in range(m):
            out[i, c] = acc[c, i]


@jit(inline=True)
def policy_row(p, v, pd, vd, a_ref, obs_p, obs_v, present, d, side, dp, dv, gain_t, fs, ints, I, J,
               u, u_nash, act, sat, tasks, side_new, da, acc):
    """One row's command: fills ``u``, ``u_nash`` (N, m), ``act``, ``sat`` (N,), ``tasks`` (N, T),
    the new kept sides ``side_new`` and, in leader mode, the shaped reference's acceleration
    offset ``da`` (m,) (zero otherwise).

    ``side`` is the kept sides handed on from the last step ((N, K + V); (1, K) in leader
    mode, the reference's); ``side_new`` has its shape and may be ``side`` itself (it is read
    first). ``dp``, ``dv`` (m,) are the shaped reference's offset now (leader mode). ``gain_t``
    is the Nash gain transposed (2N, N); ``acc`` (m, N) is scratch.
    """
    N, m = p.shape
    mode, leader, broadcast, saturate = ints[0], ints[1], ints[2], ints[3]
    thesis, enclose, team_sides = ints[4] != 0, ints[5] != 0, ints[6] != 0
    kp_ref, u_max, k_p, k_d, min_slide, w_obs, w_veh, gap, vdist, pull = (
        fs[0], fs[1], fs[2], fs[3], fs[4], fs[5], fs[6], fs[7], fs[8], fs[10])
    newton = ints[7]
    da[:] = 0.0
    act[:] = False
    sat[:] = False
    tasks[:, :] = False
    if mode == 0:                                          # the zero floor
        u[:, :] = 0.0
        u_nash[:, :] = 0.0
        side_new[:, :] = side
        return
    shaped = mode == 3
    if shaped:                                             # NSB shapes the formation's reference
        kd_ref = 2 * kp_ref ** 0.5
        a_nom = np.empty((1, m))
        p_r = np.empty((1, m))
        v_r = np.empty((1, m))
        for c in range(m):
            a_nom[0, c] = a_ref[c] - kp_ref * dp[c] - kd_ref * dv[c]
            p_r[0, c] = pd[leader, c] + dp[c]
            v_r[0, c] = vd[leader, c] + dv[c]
        a_r = np.empty((1, m))
        act_r = np.empty((1, side.shape[1]), np.bool_)
        smooth_command(p_r, v_r, a_nom, p_r, obs_p, obs_v, present, d, side, k_p, k_d, thesis, min_slide, w_obs, w_veh,
                       enclose, gap, team_sides, -1.0, I[:0], J[:0], pull, newton, a_r, act_r, side_new)
        for c in range(m):
            da[c] = a_r[0, c] - a_ref[c]
        tasks[leader] = act_r[0]
        act[leader] = act_r[0].any()
        _error_product(p, v, pd, vd, dp, dv, True, gain_t, acc, u_nash)
        for i in range(N):                                 # u_nash = ff - K e
            for c in range(m):
                u_nash[i, c] = (a_r[0, c] if (broadcast or i == leader) else a_ref[c]) - u_nash[i, c]
    else:
        _error_product(p, v, pd, vd, dp, dv, False, gain_t, acc, u_nash)
        for i in range(N):
            for c in range(m):
                u_nash[i, c] = a_ref[c] - u_nash[i, c]
    if mode == 2:                                          # every vehicle through the smooth layer
        smooth_command(p, v, u_nash, pd, obs_p, obs_v, present, d, side, k_p, k_d, thesis, min_slide, w_obs, w_veh,
                       enclose, gap, team_sides, vdist, I, J, pull, newton, u, tasks, side_new)
        for i in range(N):
            act[i] = False
            for t in range(tasks.shape[1]):      # not tasks[i].any(): a view costs two refcount calls
                act[i] = act[i] or tasks[i, t]
    else:
        u[:, :] = u_nash
        if not shaped:
            side_new[:, :] = side
    if saturate:
        for i in range(N):
            for c in range(m):
                if abs(u[i, c]) > u_max:
                    sat[i] = True
                u[i, c] = min(max(u[i, c], -u_max), u_max)


@jit
def policy_rows(state, n, m, k, d, side_in, dp, dv, gain, fs, ints, I, J, u, u_nash, act, sat, tasks, side_out, da):
    """:func:`policy_row` on every row of packed states ``state`` (B, dim) (the layout of
    :class:`~formation_env.sim.state.StateLayout`: n vehicles, m axes, k obstacle slots); the
    other arrays have a leading B. Each row is copied into one set of contiguous buffers (no
    views of strided columns, no copies of the whole batch).
    """
    zs = 2 * n * m
    ob0 = 2 * zs + m
    w = 2 * m + 2
    p, v, pd, vd = np.empty((n, m)), np.empty((n, m)), np.empty((n, m)), np.empty((n, m))
    a_ref = np.empty(m)
    obs_p, obs_v, present = np.empty((k, m)), np.empty((k, m)), np.empty(k, np.bool_)
    # the row's small inputs and outputs go through buffers of their own: a view of a batch
    # row costs two refcount calls, more than copying a few numbers (the kept sides and the
    # tasks, a hundred each, stay views)
    d_b, dp_b, dv_b, da_b = np.empty(k), np.empty(m), np.empty(m), np.empty(m)
    u_b, nash_b = np.empty((n, m)), np.empty((n, m))
    act_b, sat_b = np.empty(n, np.bool_), np.empty(n, np.bool_)
    gain_t, acc = np.ascontiguousarray(gain.T), np.empty((m, n))
    for b in range(state.shape[0]):
        for i in range(n):
            for c in range(m):
                p[i, c] = state[b, 2 * m * i + c]
                v[i, c] = state[b, 2 * m * i + m + c]
                pd[i, c] = state[b, zs + 2 * m * i + c]
                vd[i, c] = state[b, zs + 2 * m * i + m + c]
        for c in range(m):
            a_ref[c] = state[b, 2 * zs + c]
            dp_b[c] = dp[b, c]
            dv_b[c] = dv[b, c]
        for j in range(k):
            for c in range(m):
                obs_p[j, c] = state[b, ob0 + w * j + c]
                obs_v[j, c] = state[b, ob0 + w * j + m + c]
            present[j] = state[b, ob0 + w * j + 2 * m + 1] > 0.5
            d_b[j] = d[b, j]
        policy_row(p, v, pd, vd, a_ref, obs_p, obs_v, present, d_b, side_in[b], dp_b, dv_b, gain_t, fs, ints, I, J,
                   u_b, nash_b, act_b, sat_b, tasks[b], side_out[b], da_b, acc)
        for i in range(n):
            act[b, i] = act_b[i]
            sat[b, i] = sat_b[i]
            for c in range(m):
                u[b, i, c] = u_b[i, c]
                u_nash[b, i, c] = nash_b[i, c]
        for c in range(m):
            da[b, c] = da_b[c]
