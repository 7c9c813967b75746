"""The core's speed-specialised kernels, each next to the plain version it must equal.

The batched core picks a formulation by batch size where the fastest one differs (a product
with a small ±1/0 matrix beats gathers for few rows, and the other way round; a (B, N, N)
distance array is cheap for small batches and a memory hog for large ones). Every choice is
made here, behind one function (compiled kernels split big batches across threads,
:mod:`formation_env.threads`), and ``tests/test_fastpaths.py`` checks each function against
its ``*_plain`` twin over the batch sizes where the choice switches: the rest of the core
reads as plain array code.

Shapes: B rows, N vehicles, m axes; a formation graph of q edges.
"""

from __future__ import annotations

import types
from typing import NamedTuple

import numpy as np

from ..threads import over_rows

#: batches up to this many rows take the edge differences as one product with a ±1/0 matrix
EDGE_PRODUCT_MAX_ROWS = 64
#: the vehicle distances come with the geometry (a (B, N, N - 1) array) up to this many vehicles in a batch
PAIRWISE_MAX_VEHICLES = 512

_compiled = None


def compiled_kernels():
    """The core's kernels where numba compiles them, else None (the array code runs).

    A namespace of :mod:`formation_env.compiled.costs` (``.costs``),
    :mod:`formation_env.compiled.layout` (``.layout``) and :mod:`formation_env.compiled.step`
    (``.step``). Imported on the first step, not with the package: importing numba takes most
    of a second. Under ``NUMBA_DISABLE_JIT`` the kernels
    would run as plain Python loops, far slower than the array code, so the array code runs
    there too.
    """
    global _compiled
    if _compiled is None:
        from ..compiled import costs, jit, layout, step
        _compiled = types.SimpleNamespace(costs=costs, layout=layout, step=step) if jit.JIT else False
    return _compiled or None


class EdgeRows:
    """Per-player running cost ``e^T G_i e`` of a formation graph, without forming G_i.

    ``e^T G_i e`` is the sum over the edges k incident to i of ``lambda_k |e_head - e_tail|^2``,
    plus ``g |e_leader|^2`` for the leader. Rows of "edge" errors: the q edges, a zero row q
    (padding) and the leader's own error q + 1; each player gathers its incident rows,
    padded with row q, and its tracking row last (row q if it is not the leader).

    Parameters
    ----------
    edges : sequence of (tail, head); running_weights : (q,); leader : int; leader_weight : float
    n_vehicles : int
    """

    def __init__(self, edges, running_weights, leader: int, leader_weight: float, n_vehicles: int) -> None:
        N, q = n_vehicles, len(edges)
        inc = [[k for k, e in enumerate(edges) if i in e] for i in range(N)]
        deg = max((len(x) for x in inc), default=0)
        self.incident = np.array([x + [q] * (deg - len(x)) + [q + 1 if i == leader else q]
                                  for i, x in enumerate(inc)], dtype=int)            # (N, deg + 1)
        self.lam = np.array(list(running_weights) + [0.0, leader_weight])             # (q + 2,)
        incidence = np.zeros((N, q))
        for k, (tail, head) in enumerate(edges):
            incidence[tail, k], incidence[head, k] = -1.0, 1.0
        self.rows_T = np.vstack([incidence.T, np.zeros((1, N)), np.eye(N)[leader]])   # (q + 2, N), ±1/0
        self.tails = np.array([e[0] for e in edges] + [0, leader], dtype=int)
        self.heads = np.array([e[1] for e in edges] + [0, leader], dtype=int)
        self.leader = leader

    def costs(self, err: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(formation (B, N), tracking (B, N))`` of errors ``err`` (B, N, 2m).

        Compiled row by row where numba is there (:func:`compiled_kernels`), else
        :meth:`costs_arrays`; they agree to rounding, and each is the same for a row whatever
        the batch size.
        """
        k = compiled_kernels()
        if k is None:
            return self.costs_arrays(err)
        formation, tracking = np.empty(err.shape[:2]), np.empty(err.shape[:2])
        err = np.ascontiguousarray(err)
        over_rows(lambda lo, hi: k.costs.player_costs(err[lo:hi], self.heads, self.tails, self.leader, self.lam,
                                                      self.incident, formation[lo:hi], tracking[lo:hi]), len(err))
        return formation, tracking

    def costs_arrays(self, err: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`costs` as array code (without numba)."""
        if err.shape[0] <= EDGE_PRODUCT_MAX_ROWS:
            dq = self.rows_T @ err                                                   # exact: ±1/0 entries
        else:
            dq = np.take(err, self.heads, axis=1) - np.take(err, self.tails, axis=1)
            dq[:, -1] = err[:, self.leader]
        per = (np.add.reduce(dq * dq, axis=2) * self.lam).take(self.incident, axis=1)  # (B, N, deg + 1)
        return ordered_sum(per[:, :, :-1]), per[:, :, -1]

    def costs_plain(self, err: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`costs` written out edge by edge (the reference the tests compare with)."""
        B, N = err.shape[:2]
        formation = np.zeros((B, N))
        q = len(self.lam) - 2
        for k in range(q):
            d = err[:, self.heads[k]] - err[:, self.tails[k]]
            c = self.lam[k] * np.sum(d * d, axis=-1)
            formation[:, self.tails[k]] += c
            formation[:, self.heads[k]] += c
        tracking = np.zeros((B, N))
        tracking[:, self.leader] = self.lam[-1] * np.sum(err[:, self.leader] ** 2, axis=-1)
        return formation, tracking


def ordered_sum(x: np.ndarray) -> np.ndarray:
    """Sum over the last axis in index order, whatever the batch size.

    numpy sums axes shorter than 8 in order and longer ones pairwise; slice by slice keeps
    one order, so a row's result does not depend on how many rows are in the batch.
    """
    if x.shape[-1] < 8:
        return np.add.reduce(x, axis=-1)
    out = np.zeros(x.shape[:-1])
    for j in range(x.shape[-1]):
        out += x[..., j]
    return out


def nearest_vehicle_distance(p: np.ndarray) -> np.ndarray:
    """Centre distance of every vehicle to its nearest other vehicle, (B, N), for large batches.

    Compiled row by row where numba is there, else :func:`nearest_vehicle_distance_arrays`: the
    same values bit for bit (the same squares and sums, one root of the minimum).
    """
    k = compiled_kernels()
    if k is None:
        return nearest_vehicle_distance_arrays(p)
    out, p = np.empty(p.shape[:2]), np.ascontiguousarray(p)
    over_rows(lambda lo, hi: k.costs.nearest_vehicle_distance(p[lo:hi], out[lo:hi]), len(p))
    return out


def nearest_vehicle_distance_arrays(p: np.ndarray) -> np.ndarray:
    """:func:`nearest_vehicle_distance` as array code: one vehicle at a time keeps the temporaries
    at (B, N) instead of (B, N, N)."""
    B, N, m = p.shape
    x = [p[:, :, a] for a in range(m)]
    best = np.full((B, N), np.inf)
    for j in range(N):
        d2 = sum((x[a] - x[a][:, j:j + 1]) ** 2 for a in range(m))
        d2[:, j] = np.inf
        np.minimum(best, d2, out=best)
    return np.sqrt(best)


def nearest_vehicle_distance_plain(p: np.ndarray) -> np.ndarray:
    """:func:`nearest_vehicle_distance` by one (B, N, N) broadcast."""
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
    d[:, np.arange(p.shape[1]), np.arange(p.shape[1])] = np.inf
    return d.min(axis=2)


def relative(p, v, p_d, v_d, obs_p) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(err (B, N, 2m), obs_rel (B, N, K, m), obs_dist (B, N, K), slot_dist (B, N))`` of the core's arrays (see
    :class:`~formation_env.sim.geometry.Geometry`): compiled row by row where numba is there,
    else :func:`relative_arrays`, the same values bit for bit. Shapes are the caller's to get right."""
    k = compiled_kernels()
    if k is None:
        return relative_arrays(p, v, p_d, v_d, obs_p)
    (B, N, m), K = np.shape(p), np.shape(obs_p)[1]
    err, rel, dist, slot = np.empty((B, N, 2 * m)), np.empty((B, N, K, m)), np.empty((B, N, K)), np.empty((B, N))
    c = np.ascontiguousarray
    ins = c(p), c(v), c(p_d), c(v_d), c(obs_p)
    outs = err, rel, dist, slot
    over_rows(lambda lo, hi: k.layout.relative_rows(*(x[lo:hi] for x in ins + outs)), B)
    return err, rel, dist, slot


def relative_arrays(p, v, p_d, v_d, obs_p) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`relative` as array code."""
    rel = obs_p[:, None] - p[:, :, None]
    err = np.concatenate([p - p_d, v - v_d], axis=-1)
    return err, rel, np.sqrt(sq_norm(rel)), np.sqrt(sq_norm(err[..., :p.shape[-1]]))


def sq_norm(x: np.ndarray) -> np.ndarray:
    """Squared norm over the last (short) axis, written out: faster than a reduction over it."""
    out = x[..., 0] * x[..., 0]
    for a in range(1, x.shape[-1]):
        out = out + x[..., a] * x[..., a]
    return out


def pack_states(layout, p, v, p_d, v_d, a_ref, obs_p, obs_v, obs_r, obs_present, t) -> np.ndarray:
    """The core's states (B, dim): :meth:`StateLayout.pack <formation_env.sim.state.StateLayout.pack>`
    of ``layout``, compiled row by row where numba is there (the same values bit for bit).

    For the core's own arrays, whose shapes it knows: the kernel does not check them, the
    public ``StateLayout.pack`` (array code, numpy's shape errors) is what users call.
    """
    k = compiled_kernels()
    if k is None:
        return layout.pack(p, v, p_d, v_d, a_ref, obs_p, obs_v, obs_r, obs_present, t)
    out = np.empty((np.shape(p)[0], layout.dim))
    c = np.ascontiguousarray
    ins = tuple(c(x) for x in (p, v, p_d, v_d, a_ref, obs_p, obs_v, obs_r, obs_present, t)) + (out,)
    over_rows(lambda lo, hi: k.layout.pack_rows(*(x[lo:hi] for x in ins)), len(out))
    return out


class Advanced(NamedTuple):
    """What :func:`advance` returns: the state reached and what the envs read of it (fresh arrays)."""

    p: np.ndarray                      # (B, N, m) positions
    v: np.ndarray                      # (B, N, m) velocities
    slot_dist: np.ndarray              # (B, N) distances from the slots
    obstacle_clearance: np.ndarray     # (B, N), inf where no obstacle is present
    vehicle_clearance: np.ndarray      # (B, N)
    formation: np.ndarray              # (B, N) edge cost rates, as EdgeRows.costs
    tracking: np.ndarray               # (B, N)
    state: np.ndarray                  # (B, dim) packed, as pack_states


def advance(p, v, u, dt, steps, tables, obstacles, vehicle_radius, edges, dim) -> Advanced | None:
    """The core's step (:func:`~formation_env.sim.dynamics.step`) and what the envs read of the
    state reached, in one compiled pass over each row (:mod:`formation_env.compiled.step`), or
    None where that does not apply: without numba, and for rows past the reference's tables.

    ``steps`` (B,) are the rows' step counts after the move, ``tables`` the reference at every
    step (positions, velocities, accelerations), ``obstacles`` the rows' (centres, velocities,
    appearance times, radii), ``edges`` the :class:`EdgeRows` of the costs. The values are
    those of the array route bit for bit (``tests/test_fastpaths.py``).
    """
    k = compiled_kernels()
    p_tab, v_tab, a_tab = tables
    if k is None or steps.max() >= len(p_tab):
        return None
    B, N, m = p.shape
    c = np.ascontiguousarray
    ins = (c(p), c(v), c(u, dtype=float), c(steps, dtype=np.int64))
    rows = tuple(c(x) for x in obstacles)
    out = Advanced(np.empty((B, N, m)), np.empty((B, N, m)), *(np.empty((B, N)) for _ in range(5)), np.empty((B, dim)))

    def work(lo, hi):
        s = slice(lo, hi)
        k.step.advance_rows(*(x[s] for x in ins), dt, p_tab, v_tab, a_tab, *(x[s] for x in rows),
                            float(vehicle_radius), edges.heads, edges.tails, edges.leader, edges.lam, edges.incident,
                            *(x[s] for x in out))

    over_rows(work, B)
    return out
