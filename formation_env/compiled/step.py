"""One step of the batched core, row by row: the move and everything the envs read of the new state.

:meth:`BatchCore.step <formation_env.sim.core.BatchCore.step>` for large batches: the
zero-order hold, then at the new time what every step reads of the state reached: the
distances from the slots, the clearances, the players' edge costs and the packed state (the
observation of the vector env, the policies' input), in one pass over each row instead of a
dozen (B, N, ...) array passes and four kernel calls. The rest of the geometry (the offsets of
the obstacles, the surface distances) is what the local observations read; the core computes
it from the new state when one is asked for. The arithmetic is the array code's and the other
kernels' (:func:`~.layout.relative_rows`, :func:`~.layout.pack_rows`, :func:`~.costs.player_costs`,
:func:`~.costs.nearest_vehicle_distance`), in the same order, so every output is the same bit
for bit (``tests/test_fastpaths.py`` steps both routes and compares).
"""

from __future__ import annotations

import math

import numpy as np

from .costs import edge_terms, formation_term, nearest_sq
from .jit import jit


@jit
def advance_rows(p, v, u, steps, dt, p_tab, v_tab, a_tab, center, velocity, appear, radius, rv,
                 heads, tails, leader, lam, incident,
                 p_new, v_new, slot, obs_clear, veh_clear, formation, tracking, state):
    """Advance rows by ``u`` (B, N, m) over ``dt`` and fill what is read of the state reached.

    ``steps`` (B,) are the rows' step counts after the move (each below the tables' length);
    ``p_tab``, ``v_tab`` (S + 1, N, m) and ``a_tab`` (S + 1, m) the reference at every step;
    the obstacles' ``center``, ``velocity`` (B, K, m), ``appear`` and ``radius`` (B, K); ``rv``
    the vehicles' radius; the edge rows of :class:`~formation_env.sim.fastpaths.EdgeRows`. Fills
    the new positions and velocities (B, N, m), the distances from the slots, the clearances to
    a present obstacle and to another vehicle (inf where there is none), the edge cost rates
    ``formation`` and ``tracking`` (B, N) and the packed ``state`` (B, dim).
    """
    B, N, m = p.shape
    K = center.shape[1]
    zs = 2 * N * m
    hold = 0.5 * dt * dt
    two_rv = 2 * rv
    per = np.empty(lam.shape[0])
    deg = incident.shape[1] - 1
    err, obs_p, present = np.empty((N, 2 * m)), np.empty((K, m)), np.empty(K, np.bool_)    # one row's scratch
    for b in range(B):
        k = steps[b]
        t = k * dt
        for i in range(N):
            for c in range(m):
                # summed in dynamics.step's order, p + dt v + (dt^2 / 2) u
                p_new[b, i, c] = p[b, i, c] + dt * v[b, i, c] + hold * u[b, i, c]
                v_new[b, i, c] = v[b, i, c] + dt * u[b, i, c]
        for j in range(K):
            for c in range(m):
                obs_p[j, c] = center[b, j, c] + velocity[b, j, c] * t
            present[j] = t >= appear[b, j]
        for i in range(N):
            for c in range(m):
                err[i, c] = p_new[b, i, c] - p_tab[k, i, c]
                err[i, m + c] = v_new[b, i, c] - v_tab[k, i, c]
            s = err[i, 0] * err[i, 0]
            for c in range(1, m):
                s = s + err[i, c] * err[i, c]
            slot[b, i] = math.sqrt(s)
            near = np.inf
            for j in range(K):
                if present[j]:
                    x = obs_p[j, 0] - p_new[b, i, 0]
                    s = x * x
                    for c in range(1, m):
                        x = obs_p[j, c] - p_new[b, i, c]
                        s = s + x * x
                    near = min(near, (math.sqrt(s) - radius[b, j]) - rv)    # surface, less the vehicle
            obs_clear[b, i] = near
            veh_clear[b, i] = np.sqrt(nearest_sq(p_new, b, i)) - two_rv     # one root, after the minimum
        edge_terms(err, heads, tails, leader, lam, per)
        for i in range(N):
            formation[b, i] = formation_term(per, incident, i)
            tracking[b, i] = per[incident[i, deg]]
        # the state as layout.pack_rows packs it, written out: shared as an inlined helper, the same
        # packing made this kernel 4-12 % slower (median of 30 interleaved calls at B = 4,096, one thread)
        for i in range(N):
            at = 2 * i * m
            for c in range(m):
                state[b, at + c] = p_new[b, i, c]
                state[b, at + m + c] = v_new[b, i, c]
                state[b, zs + at + c] = p_tab[k, i, c]
                state[b, zs + at + m + c] = v_tab[k, i, c]
        for c in range(m):
            state[b, 2 * zs + c] = a_tab[k, c]
        for j in range(K):
            at = 2 * zs + m + j * (2 * m + 2)
            for c in range(m):
                state[b, at + c] = obs_p[j, c]
                state[b, at + m + c] = velocity[b, j, c]
            state[b, at + 2 * m] = radius[b, j]
            state[b, at + 2 * m + 1] = 1.0 if present[j] else 0.0
        state[b, state.shape[1] - 1] = t
