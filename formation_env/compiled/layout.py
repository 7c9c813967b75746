"""The batched core's relative geometry and state vectors, row by row (:mod:`formation_env.sim.fastpaths`).

The array versions write each (B, N, ...) result through strided views and temporaries: at
B = 4,096 packing the state and the geometry were a third of a vector-env step with random
actions. Here each is one pass over the rows, with the array code's arithmetic (a difference,
squares summed in axis order, one root), so the values are the same bit for bit
(``tests/test_fastpaths.py``).
"""

from __future__ import annotations

import math

from .jit import jit


@jit
def relative_rows(p, v, p_d, v_d, obs_p, err, rel, dist, slot):
    """Fill ``err`` (B, N, 2m) ``[p - p_d, v - v_d]``, ``rel`` (B, N, K, m) ``c_k - p_i``,
    ``dist`` (B, N, K) ``|c_k - p_i|`` and ``slot`` (B, N) ``|p_i - p_d,i|`` from positions,
    velocities, slots (B, N, m) and obstacles (B, K, m)."""
    B, N, m = p.shape
    K = obs_p.shape[1]
    for b in range(B):
        for i in range(N):
            for c in range(m):
                err[b, i, c] = p[b, i, c] - p_d[b, i, c]
                err[b, i, m + c] = v[b, i, c] - v_d[b, i, c]
            s = err[b, i, 0] * err[b, i, 0]
            for c in range(1, m):
                s = s + err[b, i, c] * err[b, i, c]
            slot[b, i] = math.sqrt(s)
            for k in range(K):
                x = obs_p[b, k, 0] - p[b, i, 0]
                rel[b, i, k, 0] = x
                s = x * x
                for c in range(1, m):
                    x = obs_p[b, k, c] - p[b, i, c]
                    rel[b, i, k, c] = x
                    s = s + x * x
                dist[b, i, k] = math.sqrt(s)


@jit
def pack_rows(p, v, p_d, v_d, a_ref, obs_p, obs_v, obs_r, present, t, out):
    """Fill the states ``out`` (B, dim) in :mod:`formation_env.sim.state`'s layout (``StateLayout.pack``)."""
    B, N, m = p.shape
    K = obs_p.shape[1]
    zs = 2 * N * m
    for b in range(B):
        for i in range(N):
            at = 2 * i * m
            for c in range(m):
                out[b, at + c] = p[b, i, c]
                out[b, at + m + c] = v[b, i, c]
                out[b, zs + at + c] = p_d[b, i, c]
                out[b, zs + at + m + c] = v_d[b, i, c]
        for c in range(m):
            out[b, 2 * zs + c] = a_ref[b, c]
        for k in range(K):
            at = 2 * zs + m + k * (2 * m + 2)
            for c in range(m):
                out[b, at + c] = obs_p[b, k, c]
                out[b, at + m + c] = obs_v[b, k, c]
            out[b, at + 2 * m] = obs_r[b, k]
            out[b, at + 2 * m + 1] = 1.0 if present[b, k] else 0.0
        out[b, out.shape[1] - 1] = t[b]
