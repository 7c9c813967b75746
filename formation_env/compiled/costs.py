"""The core's per-step costs and vehicle distances, row by row (:mod:`formation_env.sim.fastpaths`).

The array versions of these make a dozen (B, N, ...) temporaries per step; at B = 4,096 they
were most of a vector-env step with random actions. Here each row is a few loops over its N
vehicles, with the arithmetic in a fixed order whatever the batch size (``tests/test_fastpaths.py``
checks them against the array code).
"""

from __future__ import annotations

import numpy as np

from .jit import jit


@jit(inline=True)
def edge_terms(err, heads, tails, leader, lam, per):
    """``per[r]`` (q + 2,) of one row's errors ``err`` (N, 2m): ``lam_r |e_head - e_tail|^2`` for
    the q edges, 0 for the padding row q, ``lam_{q+1} |e_leader|^2`` for the leader's tracking.
    Squares are summed in axis order (the episode loop's costs are these too)."""
    q = lam.shape[0] - 2
    n = err.shape[1]
    for r in range(q):
        h, t = heads[r], tails[r]
        x = err[h, 0] - err[t, 0]
        s = x * x
        for c in range(1, n):
            x = err[h, c] - err[t, c]
            s = s + x * x
        per[r] = s * lam[r]
    per[q] = 0.0 * lam[q]
    x = err[leader, 0]
    s = x * x
    for c in range(1, n):
        x = err[leader, c]
        s = s + x * x
    per[q + 1] = s * lam[q + 1]


@jit(inline=True)
def formation_term(per, incident, i):
    """Player i's formation cost rate: its incident edges' terms ``per`` summed in ``incident``'s
    order (the row's last entry, its tracking row, left out)."""
    deg = incident.shape[1] - 1
    f = per[incident[i, 0]] if deg > 0 else 0.0
    for j in range(1, deg):
        f = f + per[incident[i, j]]
    return f


@jit
def player_costs(err, heads, tails, leader, lam, incident, formation, tracking):
    """Every row's ``formation`` and ``tracking`` cost rates (B, N), filled in, from errors (B, N, 2m).

    A player's formation term is its incident edges' terms summed in ``incident``'s order; its
    last entry is its tracking row (the padding row for every player but the leader).
    """
    B, N = err.shape[0], err.shape[1]
    deg = incident.shape[1] - 1
    per = np.empty(lam.shape[0])
    for b in range(B):
        edge_terms(err[b], heads, tails, leader, lam, per)
        for i in range(N):
            formation[b, i] = formation_term(per, incident, i)
            tracking[b, i] = per[incident[i, deg]]


@jit(inline=True)
def nearest_sq(p, b, i):
    """The squared centre distance of vehicle ``i`` of row ``b`` of ``p`` (B, N, m) to its nearest
    other vehicle (inf for a team of one), squares summed in axis order. (Each pair twice, with a
    branch-free minimum, is faster than each pair once.)"""
    N, m = p.shape[1], p.shape[2]
    best = np.inf
    for j in range(N):
        if j != i:
            x = p[b, i, 0] - p[b, j, 0]
            d2 = x * x
            for c in range(1, m):
                x = p[b, i, c] - p[b, j, c]
                d2 = d2 + x * x
            best = min(best, d2)
    return best


@jit
def nearest_vehicle_distance(p, out):
    """Centre distance of every vehicle to its nearest other vehicle, ``out`` (B, N), filled in.

    The root is taken once, after the minimum of the squares, as the array version does.
    """
    B, N = p.shape[0], p.shape[1]
    for b in range(B):
        for i in range(N):
            out[b, i] = np.sqrt(nearest_sq(p, b, i))
