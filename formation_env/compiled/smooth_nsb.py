"""The smooth obstacle layer of one batch row, compiled (m = 2).

Each function is the row-by-row twin of the function of the same name in
:mod:`formation_env.control.nsb_smooth` (read that module for the law); the arithmetic
follows the array code's order where it is fixed, so the two agree to rounding
(``tests/test_compiled.py``). Arrays are one row's: N vehicles, K obstacles, T tasks,
P = N (N - 1) / 2 pairs of vehicles, m axes.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import jit


@jit(inline=True)
def task(q, qd, d, k_p, k_d, thesis, r_hat, b):
    """Unit directions ``r_hat`` (T, m) and least ``r^T q''`` ``b`` (T,) of offsets ``q``, rates ``qd``."""
    T, m = q.shape
    for t in range(T):
        s2 = q[t, 0] * q[t, 0]
        for c in range(1, m):
            s2 = s2 + q[t, c] * q[t, c]
        sigma = math.sqrt(s2)
        safe = max(sigma, 1e-12)
        for c in range(m):
            if sigma > 1e-12:
                r_hat[t, c] = q[t, c] / safe
            else:
                r_hat[t, c] = 1.0 if c == 0 else 0.0
        if thesis:
            b[t] = k_p * (d[t] - sigma)
            continue
        sd = r_hat[t, 0] * qd[t, 0]
        v2 = qd[t, 0] * qd[t, 0]
        for c in range(1, m):
            sd = sd + r_hat[t, c] * qd[t, c]
            v2 = v2 + qd[t, c] * qd[t, c]
        centripetal = max(v2 - sd * sd, 0.0) / safe
        b[t] = k_p * (d[t] - sigma) - k_d * sd - centripetal


@jit
def _dist(x, i, y, j):
    """``|x[i] - y[j]|`` over the last axis (the array code's ``norm``)."""
    s = (x[i, 0] - y[j, 0]) * (x[i, 0] - y[j, 0])
    for c in range(1, x.shape[1]):
        s = s + (x[i, c] - y[j, c]) * (x[i, c] - y[j, c])
    return math.sqrt(s)


@jit
def grow(obs_p, d, linked, both, slack):
    """Clusters grown to their closure: centres (K, m), radii (K,) and links (K, K) (``_grow``)."""
    K, m = obs_p.shape
    centre = np.zeros((K, m))
    radius = np.zeros(K)
    linked = linked.copy()
    squarings = max(1, int(math.ceil(math.log2(max(K, 2)))))
    for _ in range(K):
        for _ in range(squarings):                          # transitive closure by squaring
            grown = np.zeros((K, K), np.bool_)
            for k in range(K):
                for j in range(K):
                    if linked[k, j]:
                        for n in range(K):
                            if linked[j, n]:
                                grown[k, n] = True
            if np.array_equal(grown, linked):
                break
            linked = grown
        grouped = np.zeros(K, np.bool_)
        for k in range(K):
            total = 0.0
            count = 0
            for c in range(m):
                centre[k, c] = 0.0
            for j in range(K):
                w = d[j] if linked[k, j] else 0.0
                total += w
                count += 1 if linked[k, j] else 0
                for c in range(m):
                    centre[k, c] += w * obs_p[j, c]
            for c in range(m):
                centre[k, c] /= total
            grouped[k] = count >= 2
        for k in range(K):
            radius[k] = 0.0
            for j in range(K):
                reach = _dist(obs_p, j, centre, k) + d[j] if linked[k, j] else 0.0
                radius[k] = max(radius[k], reach)
        r_j = np.where(grouped, radius, d)
        c_j = obs_p.copy()
        for k in range(K):
            if grouped[k]:
                c_j[k] = centre[k]
        grown = linked.copy()
        for j in range(K):
            for k in range(K):
                if both[j, k] and grouped[k] and _dist(c_j, j, centre, k) < r_j[j] + radius[k] + slack:
                    grown[j, k] = True
                    grown[k, j] = True
        if np.array_equal(grown, linked):
            break
        linked = grown
    return centre, radius, linked


@jit
def clusters(obs_p, obs_v, d, present, slack):
    """Enclosing circles of clusters of overlapping safety circles (``_clusters``).

    Returns centre (K, m), velocity (K, m), radius (K,), root (K,), member (K,).
    """
    K, m = obs_p.shape
    both = np.zeros((K, K), np.bool_)
    linked = np.zeros((K, K), np.bool_)
    links = 0
    for k in range(K):
        for j in range(K):
            both[k, j] = present[k] and present[j]
            linked[k, j] = k == j or (both[k, j] and _dist(obs_p, k, obs_p, j) < d[k] + d[j] + slack)
            links += 1 if linked[k, j] else 0
    centre, vel, radius = obs_p.copy(), obs_v.copy(), d.copy()
    root = np.zeros(K, np.bool_)
    member = np.zeros(K, np.bool_)
    if links > K:                                           # some cluster at all
        c, r, lk = grow(obs_p, d, linked, both, slack)
        for k in range(K):
            size = 0
            first = -1
            for j in range(K):
                if lk[k, j]:
                    size += 1
                    if first < 0:
                        first = j
            member[k] = present[k] and size >= 2
            root[k] = member[k] and first == k
            for c_ in range(m):
                centre[k, c_] = c[k, c_]
                acc = 0.0
                for j in range(K):
                    acc += (1.0 if lk[k, j] else 0.0) * obs_v[j, c_]
                vel[k, c_] = acc / size
            radius[k] = r[k]
    return centre, vel, radius, root, member


@jit
def push(u_nom, r_o, qd, delta, side_prev, min_slide, shared):
    """The deadlock push (N, m) and the kept sides (N, T) (``_push``, m = 2 tangents)."""
    N, T, m = r_o.shape
    tan = np.empty((N, T, m))
    fresh = np.empty((N, T))
    for i in range(N):
        for t in range(T):
            tan[i, t, 0] = -r_o[i, t, 1]
            tan[i, t, 1] = r_o[i, t, 0]
            rel = tan[i, t, 0] * qd[i, t, 0] + tan[i, t, 1] * qd[i, t, 1]
            nom = tan[i, t, 0] * u_nom[i, 0] + tan[i, t, 1] * u_nom[i, 1]
            if abs(rel) > 1e-3:
                fresh[i, t] = np.sign(rel)
            elif abs(nom) > 1e-6:
                fresh[i, t] = np.sign(nom)
            else:
                fresh[i, t] = 1.0
    for t in range(T):
        if not shared[t]:
            continue
        # one side per cluster for the team: the one its vehicles keep, else their votes, else +1
        first = 0.0
        held_any = False
        kept_sum = 0.0
        votes = 0.0
        for i in range(N):
            held = side_prev[i, t] != 0
            if held and not held_any:
                first = side_prev[i, t]
                held_any = True
            kept_sum += side_prev[i, t]
            if delta[i, t] > 0 and not held:
                votes += fresh[i, t]
        if held_any:
            team = np.sign(kept_sum) if kept_sum != 0 else first
        else:
            team = np.sign(votes) if votes != 0 else 1.0
        for i in range(N):
            fresh[i, t] = team
    out = np.zeros((N, m))
    sense = np.zeros((N, T))
    for i in range(N):
        for t in range(T):
            if delta[i, t] > 0:
                sense[i, t] = side_prev[i, t] if side_prev[i, t] != 0 else fresh[i, t]
            coef = min_slide * (delta[i, t] if delta[i, t] > 0 else 0.0) * sense[i, t]
            for c in range(m):
                out[i, c] += coef * tan[i, t, c]
    return out, sense


@jit
def _cost(x, u, r_o, b_o, w_o, r_v, b_v, I, J, w_v, gap_o, gap_v):
    """The QP's objective at ``x``; fills the constraints' shortfalls ``gap_o``, ``gap_v``."""
    N, T, m = r_o.shape
    quad = 0.0
    pen_o = 0.0
    for i in range(N):
        for c in range(m):
            quad += (x[i, c] - u[i, c]) ** 2
        for t in range(T):
            g = 0.0
            if w_o[i, t] > 0:
                dot = r_o[i, t, 0] * x[i, 0]
                for c in range(1, m):
                    dot += r_o[i, t, c] * x[i, c]
                g = max(b_o[i, t] - dot, 0.0)
            gap_o[i, t] = g
            pen_o += w_o[i, t] * (g * g)
    pen_v = 0.0
    for p in range(I.shape[0]):
        dot = r_v[p, 0] * (x[I[p], 0] - x[J[p], 0])
        for c in range(1, m):
            dot += r_v[p, c] * (x[I[p], c] - x[J[p], c])
        g = max(b_v[p] - dot, 0.0)
        gap_v[p] = g
        pen_v += g * g
    return 0.5 * (quad + pen_o + w_v * pen_v)


@jit(inline=True)
def _cholesky_solve(H, g, n, y):
    """``y[:n] = H^-1 g[:n]`` for the symmetric positive definite top-left ``H[:n, :n]`` (overwritten)."""
    for j in range(n):
        s = H[j, j]
        for k in range(j):
            s -= H[j, k] * H[j, k]
        H[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = H[i, j]
            for k in range(j):
                s -= H[i, k] * H[j, k]
            H[i, j] = s / H[j, j]
    for i in range(n):
        y[i] = g[i]
    for i in range(n):
        for k in range(i):
            y[i] -= H[i, k] * y[k]
        y[i] /= H[i, i]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            y[i] -= H[k, i] * y[k]
        y[i] /= H[i, i]


@jit(inline=True)
def _blocks(gap_o, w_o, gap_v, I, J, parent, involved, order, starts):
    """The Hessian's diagonal blocks: vehicles joined by binding pairs, each block's members ascending.

    Fills ``order`` (N,) with the members of every block that has a binding constraint, block
    after block, blocks by their first member, and ``starts`` (N + 1,) so that
    ``order[starts[b]:starts[b + 1]]`` is block ``b``; returns the number of blocks. A vehicle
    with nothing binding is in no block: its rows of the Hessian are the identity's.
    ``parent`` (N,) and ``involved`` (N,) are scratch.
    """
    N, T = gap_o.shape
    for i in range(N):
        parent[i] = i
        involved[i] = False
        for t in range(T):
            if gap_o[i, t] > 0 and w_o[i, t] > 0:
                involved[i] = True
    for p in range(I.shape[0]):
        if gap_v[p] > 0:
            involved[I[p]] = True
            involved[J[p]] = True
            a, b = I[p], J[p]
            while parent[a] != a:
                a = parent[a]
            while parent[b] != b:
                b = parent[b]
            if a != b:
                parent[max(a, b)] = min(a, b)                # a block's root is its first member
    for i in range(N):                                       # every vehicle straight to its root
        r = i
        while parent[r] != r:
            r = parent[r]
        parent[i] = r
    n_order = 0
    n_blocks = 0
    for r in range(N):
        if not involved[r] or parent[r] != r:
            continue
        starts[n_blocks] = n_order
        n_blocks += 1
        for i in range(r, N):
            if parent[i] == r:
                order[n_order] = i
                n_order += 1
    starts[n_blocks] = n_order
    return n_blocks


@jit(inline=True)
def _block_solve(H, g, order, starts, n_blocks, m, rows, Hb, gb, yb, step):
    """``step = H^-1 g`` for the Hessian ``H`` (n, n) of :func:`solve`, one block at a time (H is kept).

    Every entry of ``H`` outside the blocks is the identity's, so the dense Cholesky route adds
    and subtracts only exact zeros there: solving each block alone (its coordinates in the same
    ascending order) gives that route's bits, in a fraction of its n^3 / 6 operations.
    ``rows``, ``gb``, ``yb`` (n,) and ``Hb`` (n, n) are scratch.
    """
    for k in range(g.shape[0]):                          # a vehicle outside every block: H^-1 g = g
        step[k] = g[k]
    for b in range(n_blocks):
        size = (starts[b + 1] - starts[b]) * m
        for k in range(starts[b], starts[b + 1]):
            for c in range(m):
                rows[(k - starts[b]) * m + c] = order[k] * m + c
        for r in range(size):
            gb[r] = g[rows[r]]
            for q in range(size):
                Hb[r, q] = H[rows[r], rows[q]]
        _cholesky_solve(Hb, gb, size, yb)
        for r in range(size):
            step[rows[r]] = yb[r]


@jit
def solve(u0, r_o, b_o, weight_o, r_v, b_v, I, J, w_v, newton_steps):
    """The team QP of one row by damped Newton (``_solve``): commands, binding constraints."""
    N, T, m = r_o.shape
    P = I.shape[0]
    n = N * m
    w_o = np.zeros((N, T))
    bo = np.zeros((N, T))
    for i in range(N):
        for t in range(T):
            if np.isfinite(b_o[i, t]):
                w_o[i, t] = weight_o[t]
                bo[i, t] = b_o[i, t]
    a = u0.copy()
    gap_o = np.zeros((N, T))
    gap_v = np.zeros(P)
    f = _cost(a, u0, r_o, bo, w_o, r_v, b_v, I, J, w_v, gap_o, gap_v)
    new = np.empty((N, m))
    go_new = np.empty((N, T))
    gv_new = np.empty(P)
    g = np.empty(n)
    H = np.empty((n, n))
    # scratch of the block solve, allocated once per row (allocations cost what a small block's solve does)
    parent, involved = np.empty(N, np.int64), np.empty(N, np.bool_)
    order, starts = np.empty(N, np.int64), np.empty(N + 1, np.int64)
    rows, gb, yb, step, Hb = np.empty(n, np.int64), np.empty(n), np.empty(n), np.empty(n), np.empty((n, n))
    for _ in range(newton_steps):
        # gradient: (a - u0) - sum_c w_c gap_c g_c
        gg = 0.0
        xx = 0.0
        for i in range(N):
            for c in range(m):
                s = 0.0
                for t in range(T):
                    s += w_o[i, t] * gap_o[i, t] * r_o[i, t, c]
                g[i * m + c] = (a[i, c] - u0[i, c]) - s
        # as np.subtract.at, then np.add.at; a slack pair adds an exact zero, so it is skipped:
        # the same values (a zero's sign at most could differ), and NaN != 0 still goes in
        for p in range(P):
            if gap_v[p] != 0.0:
                for c in range(m):
                    g[I[p] * m + c] -= w_v * gap_v[p] * r_v[p, c]
        for p in range(P):
            if gap_v[p] != 0.0:
                for c in range(m):
                    g[J[p] * m + c] += w_v * gap_v[p] * r_v[p, c]
        for k in range(n):
            gg += g[k] * g[k]
        for i in range(N):
            for c in range(m):
                xx += a[i, c] * a[i, c]
        if gg < 1e-24 * (1.0 + xx):
            break
        # Hessian: I + sum_c w_c g_c g_c^T over the constraints in force (added in the array
        # code's order: the obstacles' blocks, the pairs' four blocks, the identity last)
        H[:, :] = 0.0
        for i in range(N):
            for t in range(T):
                if gap_o[i, t] > 0 and w_o[i, t] > 0:
                    for c in range(m):
                        for e in range(m):
                            H[i * m + c, i * m + e] += w_o[i, t] * r_o[i, t, c] * r_o[i, t, e]
        for kind in range(4):                    # blocks (I, I), (J, J), (I, J), (J, I); a loop over a
            sign = 1.0 if kind < 2 else -1.0     # tuple of those arrays costs refcounts every turn
            for p in range(P):
                if gap_v[p] > 0:
                    row = I[p] if kind == 0 or kind == 2 else J[p]
                    col = I[p] if kind == 0 or kind == 3 else J[p]
                    for c in range(m):
                        for e in range(m):
                            H[row * m + c, col * m + e] += sign * (w_v * (r_v[p, c] * r_v[p, e]))
        for k in range(n):
            H[k, k] += 1.0
        n_blocks = _blocks(gap_o, w_o, gap_v, I, J, parent, involved, order, starts)
        _block_solve(H, g, order, starts, n_blocks, m, rows, Hb, gb, yb, step)
        slope = 0.0
        for k in range(n):
            slope += g[k] * step[k]
        alpha = 1.0
        f_new = f
        for _ in range(40):                      # backtracking: halve until the cost drops enough
            for i in range(N):
                for c in range(m):
                    new[i, c] = a[i, c] - alpha * step[i * m + c]
            f_new = _cost(new, u0, r_o, bo, w_o, r_v, b_v, I, J, w_v, go_new, gv_new)
            if not f_new > f - 1e-4 * alpha * slope + 1e-14 * (1.0 + abs(f)):
                break
            alpha *= 0.5
        a, new = new, a                          # the accepted point's buffers swap in: no copies
        gap_o, go_new = go_new, gap_o
        gap_v, gv_new = gv_new, gap_v
        f = f_new
    on_o = np.zeros((N, T), np.bool_)
    on_v = np.zeros(P, np.bool_)
    for i in range(N):
        for t in range(T):
            on_o[i, t] = gap_o[i, t] > 0
    for p in range(P):
        on_v[p] = gap_v[p] > 0
    return a, on_o, on_v


@jit
def _l1(x, i):
    """``sum_c |x[i, c]|``, an upper bound of ``|x[i]|`` that needs no root."""
    s = abs(x[i, 0])
    for c in range(1, x.shape[1]):
        s = s + abs(x[i, c])
    return s


@jit
def _cannot_bind(p, v, i, c_p, c_v, j, d, u_bound, k_p, k_d):
    """True when the task of vehicle ``i`` about point ``j`` of (``c_p``, ``c_v``) surely neither
    pushes nor binds for any command of size at most ``u_bound`` (False decides nothing). The
    screen runs this test written out over all vehicles (:func:`_no_vehicle_binds`,
    :func:`_no_pair_binds`); this one-task form is its statement, and the tests' second route.

    Its least ``r^T q''`` is ``b = k_p (d - sigma) - k_d sigma' - centripetal`` (or
    ``k_p (d - sigma)``), at most ``k_p (d - sigma) + k_d |q'|``; ``r^T u >= -|u|``. So
    ``k_p (sigma - d) > k_d |q'| + |u|``, with a margin far above rounding, gives ``b < r^T u``.
    """
    s2 = 0.0
    v2 = 0.0
    qd1 = 0.0
    for c in range(p.shape[1]):
        q = p[i, c] - c_p[j, c]
        qd = v[i, c] - c_v[j, c]
        s2 += q * q
        v2 += qd * qd
        qd1 += abs(qd)
    return _beyond_reach(s2, v2, k_d * qd1 + u_bound, d, k_p)


@jit
def _beyond_reach(s2, v2, reach, d, k_p):
    """``k_p (sigma - d) > reach`` with :func:`_cannot_bind`'s margin, from ``sigma^2`` and ``|q'|^2``."""
    sigma = math.sqrt(s2)
    margin = 1e-9 * (1.0 + k_p * (sigma + d) + reach + v2 / max(sigma, 1e-12))
    return k_p * (sigma - d) > reach + margin


@jit(inline=True)
def _nothing_binds(p, v, u_nom, slots, obs_p, obs_v, present, d, k_p, k_d, enclose, cluster_gap, vehicle_distance):
    """A sufficient test that :func:`smooth_command` returns ``u_nom`` unchanged, no task in charge
    and no side kept: no clusters, and every task far enough that it can neither push nor bind.

    Most rows of a batch pass it (vehicles clear of every obstacle and of each other); for them
    the layer's arrays are never built. False decides nothing: the full layer runs.
    """
    if not (k_p > 0.0 and k_d >= 0.0):
        return False
    N = p.shape[0]
    K = obs_p.shape[0]
    if enclose and K > 1:                      # a cluster adds enclosing tasks: the full layer
        for k in range(K):
            for j in range(k + 1, K):
                if present[k] and present[j] and not _dist(obs_p, k, obs_p, j) >= d[k] + d[j] + cluster_gap:
                    return False
    tested = False
    for k in range(K):
        if present[k]:
            if not _no_vehicle_binds(p, v, u_nom, obs_p, obs_v, k, d[k], k_p, k_d):
                return False
            tested = True
    if not tested:                             # that test fails on a command that is NaN or inf
        for i in range(N):
            if not math.isfinite(_l1(u_nom, i)):
                return False
    return (vehicle_distance < 0 or _pairs_clear_by_slots(p, v, u_nom, slots, vehicle_distance, k_p, k_d)
            or _no_pair_binds(p, v, u_nom, vehicle_distance, k_p, k_d))


@jit(inline=True)
def _no_vehicle_binds(p, v, u_nom, c_p, c_v, j, d, k_p, k_d):
    """:func:`_cannot_bind` for every vehicle about point ``j`` of (``c_p``, ``c_v``) with
    ``|u_i|_1`` as the command bound, written out like :func:`_no_pair_binds`."""
    N, m = p.shape
    ok = True
    for i in range(N):
        s2 = 0.0
        v2 = 0.0
        qd1 = 0.0
        u1 = abs(u_nom[i, 0])
        for c in range(m):
            q = p[i, c] - c_p[j, c]
            qd = v[i, c] - c_v[j, c]
            s2 += q * q
            v2 += qd * qd
            qd1 += abs(qd)
            if c:
                u1 = u1 + abs(u_nom[i, c])
        ok &= _beyond_reach(s2, v2, k_d * qd1 + u1, d, k_p)
    return ok


@jit(inline=True)
def _pairs_clear_by_slots(p, v, u_nom, slots, d, k_p, k_d):
    """A cheaper sufficient test than :func:`_no_pair_binds`: every vehicle so near its slot, so
    slow against vehicle 0 and with so small a command that no pair can bind. Its pass over the
    pairs is the slots' squared distances only (no root, no division, no velocities or commands);
    the rest is one pass over the vehicles.

    With ``D`` the least distance between two slots, ``E_i = |p_i - slot_i|_1`` and
    ``s_i = |v_i - v_0|_1``: ``|p_i - p_j| >= D - E_i - E_j`` and the pair's reach is at most
    ``r_i + r_j`` (``r_i = k_d s_i + |u_i|_1``), so with ``a_i = k_p E_i + r_i`` and ``A`` the sum of
    the two largest, ``k_p (D - d) > A`` (with a margin 1000 times :func:`_cannot_bind`'s, which
    the per-pair margin's growth with the distance cannot outrun) gives every pair's test. A
    team holding its shape passes it; False decides nothing (the per-pair test runs).
    """
    N, m = p.shape
    if N < 2:
        return True
    d2 = math.inf
    for i in range(N):
        for j in range(i + 1, N):
            q2 = 0.0
            for c in range(m):
                q = slots[i, c] - slots[j, c]
                q2 += q * q
            d2 = min(d2, q2)
    first = 0.0                                   # the two largest a_i
    second = 0.0
    s_max = 0.0
    for i in range(N):
        e1 = 0.0
        s1 = 0.0
        u1 = 0.0
        for c in range(m):
            e1 += abs(p[i, c] - slots[i, c])
            s1 += abs(v[i, c] - v[0, c])
            u1 += abs(u_nom[i, c])
        a = k_p * e1 + k_d * s1 + u1
        if not math.isfinite(a):
            return False
        if a > first:
            second = first
            first = a
        elif a > second:
            second = a
        s_max = max(s_max, s1)
    D = math.sqrt(d2)
    A = first + second
    low = D - A / k_p                             # least distance of any pair
    if not low > d:
        return False
    margin = 1e-6 * (1.0 + k_p * (D + d) + A + 4.0 * s_max * s_max / low)
    return k_p * (D - d) > A + margin


@jit(inline=True)
def _no_pair_binds(p, v, u_nom, d, k_p, k_d):
    """:func:`_cannot_bind` for every pair of vehicles ``i < j``, its sums written out, with
    ``|u_i - u_j|_1`` as the command bound (a superset of any ``I``, ``J``: the test is symmetric).

    No early exit and no index arrays: the loop body is straight-line code the compiler can
    pipeline, about three times faster than one call per pair on a team of ten (measured; most
    rows pass, so an exit would rarely come early).
    """
    N, m = p.shape
    ok = True
    for i in range(N):
        for j in range(i + 1, N):
            s2 = 0.0
            v2 = 0.0
            qd1 = 0.0
            du = 0.0
            for c in range(m):
                q = p[i, c] - p[j, c]
                qd = v[i, c] - v[j, c]
                s2 += q * q
                v2 += qd * qd
                qd1 += abs(qd)
                du += abs(u_nom[i, c] - u_nom[j, c])
            ok &= _beyond_reach(s2, v2, k_d * qd1 + du, d, k_p)
    return ok


@jit(inline=True)
def smooth_command(p, v, u_nom, slots, obs_p, obs_v, present, d, side_prev, k_p, k_d, thesis, min_slide,
                   obstacle_weight, vehicle_weight, enclose, cluster_gap, team_sides, vehicle_distance, I, J,
                   enclosing_pull, newton_steps, u_out, active_out, side_out):
    """One row's commands ``u_out`` (N, m), binding tasks ``active_out`` (N, K + V) and kept sides
    ``side_out`` (N, K + V), filled (``side_out`` may be ``side_prev`` itself: it is read first).

    ``vehicle_distance < 0``: vehicles are not obstacles of one another (V = 0), else V = N
    and ``I``, ``J`` are the pairs ``i < j`` in ``np.triu_indices`` order. ``enclosing_pull`` and
    ``newton_steps`` are the array module's ``ENCLOSING_PULL`` and ``NEWTON_STEPS``.
    """
    if _nothing_binds(p, v, u_nom, slots, obs_p, obs_v, present, d, k_p, k_d, enclose, cluster_gap,
                      vehicle_distance):
        u_out[:, :] = u_nom
        active_out[:, :] = False
        side_out[:, :] = 0.0
        return
    u, active, side = _full_command(p, v, u_nom, obs_p, obs_v, present, d, side_prev, k_p, k_d, thesis, min_slide,
                                    obstacle_weight, vehicle_weight, enclose, cluster_gap, team_sides,
                                    vehicle_distance, I, J, enclosing_pull, newton_steps)
    u_out[:, :] = u
    active_out[:, :] = active
    side_out[:, :] = side


@jit
def _full_command(p, v, u_nom, obs_p, obs_v, present, d, side_prev, k_p, k_d, thesis, min_slide,
                  obstacle_weight, vehicle_weight, enclose, cluster_gap, team_sides, vehicle_distance, I, J,
                  enclosing_pull, newton_steps):
    """:func:`smooth_command` in full: every task built, pushed, checked and solved."""
    N, m = p.shape
    K = obs_p.shape[0]
    V = N if vehicle_distance >= 0 else 0
    active = np.zeros((N, K + V), np.bool_)
    side = np.zeros((N, K + V))
    u0 = u_nom.copy()
    E = 0
    r_o = np.zeros((N, 0, m))
    b_o = np.zeros((N, 0))
    weight_o = np.zeros(0)
    if K:
        if enclose and K > 1:              # one obstacle is never a cluster
            env_c, env_v, env_d, root, member = clusters(obs_p, obs_v, d, present, cluster_gap)
        else:
            env_c, env_v, env_d = obs_p, obs_v, d
            root = np.zeros(K, np.bool_)
            member = np.zeros(K, np.bool_)
        if root.any():
            E = K
        T = K + E
        centres = np.empty((T, m))
        velocities = np.empty((T, m))
        radii = np.empty(T)
        there = np.empty(T, np.bool_)
        centres[:K] = obs_p
        velocities[:K] = obs_v
        radii[:K] = d
        there[:K] = present
        if E:
            centres[K:] = env_c
            velocities[K:] = env_v
            radii[K:] = env_d
            there[K:] = root
        r_o = np.empty((N, T, m))
        b_o = np.empty((N, T))
        qd = np.empty((N, T, m))
        q = np.empty((T, m))
        for i in range(N):
            for t in range(T):
                for c in range(m):
                    q[t, c] = p[i, c] - centres[t, c]
                    qd[i, t, c] = v[i, c] - velocities[t, c]
            task(q, qd[i], radii, k_p, k_d, thesis, r_o[i], b_o[i])
        delta = np.empty((N, T))
        pushing = False
        for i in range(N):
            for t in range(T):
                if not there[t]:
                    b_o[i, t] = -np.inf
                if t >= K:          # a vehicle inside a cluster's new circle is led out gently
                    b_o[i, t] = min(b_o[i, t], enclosing_pull)
                dot = r_o[i, t, 0] * u_nom[i, 0]
                for c in range(1, m):
                    dot += r_o[i, t, c] * u_nom[i, c]
                delta[i, t] = 0.0 if (t < K and member[t]) else b_o[i, t] - dot
                pushing = pushing or delta[i, t] > 0
        weight_o = np.empty(T)
        weight_o[:K] = obstacle_weight
        weight_o[K:] = vehicle_weight
        if pushing and min_slide > 0:
            kept = np.empty((N, T))
            kept[:, :K] = side_prev[:, :K]
            kept[:, K:] = side_prev[:, :E]
            shared = np.zeros(T, np.bool_)
            if team_sides:
                shared[K:] = True
            extra, sense = push(u_nom, r_o, qd, delta, kept, min_slide, shared)
            for i in range(N):
                for c in range(m):
                    u0[i, c] = u0[i, c] + extra[i, c]
                for k in range(K):
                    side[i, k] = sense[i, K + k] if (E and member[k]) else sense[i, k]
    P = I.shape[0] if V else 0
    r_v = np.empty((P, m))
    b_v = np.empty(P)
    if P:
        qv = np.empty((P, m))
        qdv = np.empty((P, m))
        for k in range(P):
            for c in range(m):
                qv[k, c] = p[I[k], c] - p[J[k], c]
                qdv[k, c] = v[I[k], c] - v[J[k], c]
        task(qv, qdv, np.full(P, vehicle_distance), k_p, k_d, thesis, r_v, b_v)
    broken = False
    for i in range(N):
        for t in range(r_o.shape[1]):
            dot = r_o[i, t, 0] * u0[i, 0]
            for c in range(1, m):
                dot += r_o[i, t, c] * u0[i, c]
            broken = broken or dot - b_o[i, t] < 0
    for k in range(P):
        dot = r_v[k, 0] * (u0[I[k], 0] - u0[J[k], 0])
        for c in range(1, m):
            dot += r_v[k, c] * (u0[I[k], c] - u0[J[k], c])
        broken = broken or dot - b_v[k] < 0
    if not broken:
        return u0, active, side
    a, on_o, on_v = solve(u0, r_o, b_o, weight_o, r_v[:P], b_v[:P], I[:P], J[:P], vehicle_weight, newton_steps)
    for i in range(N):
        for k in range(K):
            active[i, k] = on_o[i, k] or (E > 0 and on_o[i, K + k])
    for k in range(P):
        active[I[k], K + J[k]] = on_v[k]
        active[J[k], K + I[k]] = on_v[k]
    return a, active, side
