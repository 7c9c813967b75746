r"""The smooth obstacle layer (the default): NSB tasks as barrier constraints of one team QP.

Every task of :mod:`formation_env.control.nsb` asks the distance ``sigma`` to an obstacle to
behave at least like a damped spring toward the safety radius ``d``:

.. math::
    \ddot\sigma = \hat r^T \ddot q + c \;\ge\; -k_p (\sigma - d) - k_d \dot\sigma,
    \qquad c = (|\dot q|^2 - \dot\sigma^2) / \sigma ,

an exponential control barrier function of ``h = sigma - d`` (``h'' + k_d h' + k_p h >= 0``):
with ``k_d^2 >= 4 k_p`` a vehicle outside the circle never enters it while the constraint holds,
whatever its speed. For an obstacle moving at constant velocity ``q'' = a_i``, the vehicle's
acceleration; for two vehicles ``q'' = a_i - a_j``. The applied commands of the whole team are
the ones closest to the nominal (Nash) commands ``u0`` that meet the constraints,

.. math::
    a^* = \arg\min_a \sum_i |a_i - u_{0,i}|^2 + \sum_c w_c \max(0, b_c - g_c^T a)^2 ,

with each constraint as a penalty of weight ``w_c`` (obstacles ``obstacle_weight``, nearly hard;
pairs of vehicles ``vehicle_weight``, which give way first where the two conflict). With one
constraint in force this is the NSB command of the thesis's eq. 36 at acceleration level (up to
``1 / (1 + w)`` of the shortfall): the radial part is the task's, the tangential part the
nominal's, its projection onto the task's null space. What changes against the switched layer
is when a task is in charge: exactly while its constraint binds at the team's solution (with
one constraint in force, while the nominal would break it; with several, one may meet another's
for a while), with no activation circle and no hysteresis band. The objective is strongly convex and its data are
smooth in the state, so its minimiser is a Lipschitz function of the state: the command cannot
jump when a task takes charge or lets go. (Constraints still come into force and leave it; the
command stays continuous through that. Where the state itself jumps, an obstacle appearing or
a cluster below forming, the command does too.)

**One QP for the team.** A constraint between two vehicles is met by whichever of them can
move: a vehicle pinned against an obstacle leaves the whole pair's share to the other one.
Split in fixed halves, the pinned vehicle would face two nearly opposite constraints whose
compromise lies far away.

**Head-on deadlock.** Where the nominal points straight at an obstacle its tangential part
vanishes and the vehicle would stop on the circle. Each real obstacle whose constraint the
nominal breaks, by ``delta = b - r^T u_nom > 0``, adds ``min_slide * delta`` along its tangent
to the command the QP starts from, on a side kept while ``delta > 0`` (chosen when it becomes
positive: the side the vehicle already passes on, so that vehicles on the same side of an
obstacle go round it the same way; else the side of the nominal's tangential part; else +90
degrees). The push grows from zero with ``delta``, so it is continuous too.

**Clusters.** A vehicle driven into the wedge between two overlapping safety circles, or into
a gap narrower than ``cluster_gap`` between two, would stay there: no local law leaves such a
pocket. Each cluster of circles that overlap (transitively, and counting a circle that
overlaps a cluster's enclosing circle) adds the circle enclosing it as a constraint of weight
``vehicle_weight``, asking at most ``ENCLOSING_PULL`` of a vehicle already inside it, and the
push goes round that circle instead of round its members.

**One side of a cluster for the team** (``team_sides``). The circle round a cluster is large,
and two neighbours reaching it at different moments may pick opposite sides; pressed together
on it (their pair constraint binding), each one's push then points into the other and both
stall. A vehicle starting to push round a cluster takes the side the team already keeps for it
(most of the vehicles keeping one; a tie: the lowest-indexed one's), else the side most of the
vehicles starting at the same step would pick, else +1. Lone obstacles keep the per-vehicle
rule: a formation splitting round a small obstacle is the thesis's behaviour.
"""

from __future__ import annotations

import numpy as np

from ..sim.geometry import norm, sq_norm

#: the most radial acceleration a cluster's enclosing circle asks for [m/s^2]
ENCLOSING_PULL = 1.0
#: Newton steps at most (the active set of a few constraints settles in two to five)
NEWTON_STEPS = 50


def smooth_command(p, v, u_nom, obs_p, obs_v, obs_present, safety_radius, side_prev, params, *,
                   vehicle_distance: float | None, tangent):
    """The smooth layer's commands of every vehicle, batched (arguments as ``nsb_command``).

    ``tangent(r_hat, u)`` gives unit tangents (the switched layer's ``_tangent``). Returns
    the commands (B, N, m), which tasks bind at them (B, N, K + V) and the kept sides
    (B, N, K + V; V = N with ``vehicle_distance``, else 0).
    """
    B, N, m = p.shape
    K = obs_p.shape[1]
    V = N if vehicle_distance is not None else 0
    active = np.zeros((B, N, K + V), bool)
    side = np.zeros((B, N, K + V))
    u0 = u_nom.copy()
    if K:
        # the real obstacles, then (in batches where some cluster exists) one enclosing circle per
        # cluster of overlapping safety circles, in the slot of its root obstacle
        if params.enclose_clusters:
            env_c, env_v, env_d, root, member = _clusters(obs_p, obs_v, safety_radius, obs_present,
                                                          params.cluster_gap)
        else:
            root = member = np.zeros((B, K), bool)
        E = K if root.any() else 0
        centres, velocities, radii, there = obs_p, obs_v, safety_radius, obs_present
        if E:
            centres, velocities = np.concatenate([obs_p, env_c], axis=1), np.concatenate([obs_v, env_v], axis=1)
            radii, there = np.concatenate([safety_radius, env_d], axis=1), np.concatenate([obs_present, root], axis=1)
        r_o, b_o, qd = _task(p[:, :, None, :] - centres[:, None], v[:, :, None, :] - velocities[:, None],
                             radii[:, None, :], params)
        b_o = np.where(there[:, None, :], b_o, -np.inf)                 # (B, N, K + E): r^T a_i >= b
        # a vehicle already inside a cluster's circle when it forms (a moving or appearing obstacle
        # closing a gap) is led out of it gently, not thrown out
        b_o[:, :, K:] = np.minimum(b_o[:, :, K:], ENCLOSING_PULL)
        weight_o = np.concatenate([np.full(K, params.obstacle_weight), np.full(E, params.vehicle_weight)])
        delta = b_o - np.einsum("bnkm,bnm->bnk", r_o, u_nom)
        # the push goes round a lone obstacle or round a cluster's enclosing circle, never round a
        # member of a cluster (the wedge between two members is where it would trap the vehicle)
        delta[:, :, :K] = np.where(member[:, None, :], 0.0, delta[:, :, :K])
        if (delta > 0).any() and params.min_slide > 0 and m > 1:
            # a cluster's kept side lives in its root obstacle's slot (members keep none)
            kept = np.concatenate([side_prev[:, :, :K], side_prev[:, :, :E]], axis=2)
            shared = np.arange(K + E) >= K if params.team_sides else np.zeros(K + E, bool)
            push, sense = _push(u_nom, r_o, qd, delta, kept, params, tangent, shared)
            u0 = u0 + push
            side[:, :, :K] = np.where(member[:, None, :], sense[:, :, K:], sense[:, :, :K]) if E else sense
    else:
        E = 0
        r_o, b_o, weight_o = np.zeros((B, N, 0, m)), np.zeros((B, N, 0)), np.zeros(0)
    if V:
        I, J = np.triu_indices(N, 1)                                    # pair p = (I[p], J[p])
        r_v, b_v, _ = _task(p[:, I] - p[:, J], v[:, I] - v[:, J], vehicle_distance, params)   # r^T (a_i - a_j) >= b
    else:
        I = J = np.zeros(0, dtype=np.intp)
        r_v, b_v = np.zeros((B, 0, m)), np.zeros((B, 0))
    slack_o = np.einsum("bnkm,bnm->bnk", r_o, u0) - b_o
    slack_v = np.einsum("bpm,bpm->bp", r_v, u0[:, I] - u0[:, J]) - b_v
    rows = np.flatnonzero((slack_o < 0).any(axis=(1, 2)) | (slack_v < 0).any(axis=1))
    a = u0
    if rows.size:
        a = u0.copy()
        out, on_o, on_v = _solve(u0[rows], r_o[rows], b_o[rows], weight_o, r_v[rows], b_v[rows], (I, J), params)
        a[rows] = out
        active[rows, :, :K] = on_o[..., :K]
        if E:
            active[rows, :, :K] |= on_o[..., K:]                 # a cluster's circle: reported on its root
        if V:
            pair_on = np.zeros((rows.size, N, N), bool)
            pair_on[:, I, J] = on_v
            pair_on[:, J, I] = on_v
            active[rows, :, K:] = pair_on
    return a, active, side


def _push(u_nom, r_o, qd, delta, side_prev, params, tangent, shared):
    """The deadlock push and the kept sides (see the module docstring), shapes (B, N, m), (B, N, T).

    ``shared`` (T,) marks the tasks the team goes round on one side (clusters' circles).
    """
    pushing = delta > 0
    t = tangent(r_o, u_nom[:, :, None, :])                             # (B, N, T, m)
    turn_rel = np.sum(t * qd, axis=-1)                                 # the side the vehicle passes on
    turn_nom = np.sum(t * u_nom[:, :, None, :], axis=-1)
    fresh = np.where(np.abs(turn_rel) > 1e-3, np.sign(turn_rel),
                     np.where(np.abs(turn_nom) > 1e-6, np.sign(turn_nom), 1.0))
    if shared.any():
        # one side per cluster for the whole team: the one its vehicles keep (most of them; a tie:
        # the lowest-indexed one's), else the one most of those starting to push would pick, else
        # +1. Split round a big circle, two vehicles pressed together would push into each other.
        held = side_prev != 0
        first = np.take_along_axis(side_prev, np.argmax(held, axis=1)[:, None, :], axis=1)[:, 0]
        kept_sum = side_prev.sum(axis=1)
        votes = np.sum(np.where(pushing & ~held, fresh, 0.0), axis=1)
        team = np.where(held.any(axis=1), np.where(kept_sum != 0, np.sign(kept_sum), first),
                        np.where(votes != 0, np.sign(votes), 1.0))                       # (B, T)
        fresh = np.where(shared, team[:, None, :], fresh)
    sense = np.where(pushing, np.where(side_prev != 0, side_prev, fresh), 0.0)
    push = params.min_slide * np.where(pushing, delta, 0.0) * sense
    return np.einsum("bnt,bntm->bnm", push, t), sense


def _clusters(obs_p, obs_v, d, present, slack=0.0):
    """The circle enclosing each cluster of present obstacles whose safety circles overlap.

    Circles less than ``slack`` apart count as overlapping (a gap no formation passes).

    Returns, per obstacle slot (B, K): the enclosing circle's centre and velocity (B, K, m)
    and radius, whether the slot is the root of a cluster of two or more (its lowest index;
    the circle is only there for roots), and whether the obstacle belongs to such a cluster.
    The centre is the mean of the members' centres weighted by their safety radii, the radius
    reaches every member's circle; the circle moves at the members' mean velocity. A circle
    that overlaps an enclosing circle joins its cluster (else the wedge between the two would
    trap a vehicle again), until no more join.
    """
    B, K, m = obs_p.shape
    both = present[:, :, None] & present[:, None, :]
    gap = norm(obs_p[:, :, None] - obs_p[:, None])
    linked = ((gap < d[:, :, None] + d[:, None, :] + slack) & both) | np.eye(K, dtype=bool)
    centre, vel, radius = obs_p.copy(), obs_v.copy(), d.copy()
    root, member = np.zeros((B, K), bool), np.zeros((B, K), bool)
    rows = np.flatnonzero(linked.sum(axis=(1, 2)) > K)                # rows with any cluster at all
    if rows.size:
        c, r, lk = _grow(obs_p[rows], d[rows], linked[rows], both[rows], slack)
        size = lk.sum(axis=-1)
        member[rows] = present[rows] & (size >= 2)
        root[rows] = member[rows] & (np.argmax(lk, axis=-1) == np.arange(K))
        centre[rows], radius[rows] = c, r
        vel[rows] = np.einsum("bkj,bjm->bkm", lk.astype(float), obs_v[rows]) / size[..., None]
    return centre, vel, radius, root, member


def _grow(obs_p, d, linked, both, slack):
    """Clusters grown to their closure (see ``_clusters``): centres, radii and links."""
    K = obs_p.shape[1]

    for _ in range(K):
        for _ in range(max(1, int(np.ceil(np.log2(max(K, 2)))))):  # transitive closure by squaring
            wider = linked.astype(np.float32)                      # (float: BLAS; integer matmul is not)
            grown = (wider @ wider) > 0
            if np.array_equal(grown, linked):
                break
            linked = grown
        w = linked * d[:, None, :]
        centre = np.einsum("bkj,bjm->bkm", w, obs_p) / np.sum(w, axis=-1, keepdims=True)
        reach = norm(obs_p[:, None] - centre[:, :, None]) + d[:, None, :]                 # (B, K, K)
        radius = np.where(linked, reach, 0.0).max(axis=-1)
        grouped = linked.sum(axis=-1) >= 2
        # obstacle j's circle (or its cluster's) overlapping the enclosing circle of k's cluster
        r_j = np.where(grouped, radius, d)
        c_j = np.where(grouped[..., None], centre, obs_p)
        touch = norm(c_j[:, :, None] - centre[:, None]) < r_j[:, :, None] + radius[:, None, :] + slack
        touch &= both & grouped[:, None, :]
        grown = linked | touch | np.swapaxes(touch, 1, 2)
        if np.array_equal(grown, linked):
            break
        linked = grown
    return centre, radius, linked


def _task(q, qd, d, params):
    """Unit directions, the least ``r^T q''`` allowed, and the relative velocities of pairs."""
    sigma = norm(q)
    safe = np.maximum(sigma, 1e-12)
    e_x = np.zeros(q.shape[-1])
    e_x[0] = 1.0
    r_hat = np.where((sigma > 1e-12)[..., None], q / safe[..., None], e_x)
    sigma_d = np.sum(r_hat * qd, axis=-1)
    if params.level == "thesis":     # eq. 36 literally: the velocity-level output as the radial acceleration
        return r_hat, params.k_p * (d - sigma), qd
    centripetal = np.maximum(sq_norm(qd) - sigma_d ** 2, 0.0) / safe
    return r_hat, params.k_p * (d - sigma) - params.k_d * sigma_d - centripetal, qd


def _solve(u0, r_o, b_o, weight_o, r_v, b_v, pairs, params):
    """The team QP of R batch rows by damped Newton (see the module docstring).

    ``u0`` (R, N, m); obstacle constraints ``r_o`` (R, N, K, m) ``>= b_o`` (R, N, K) of weights
    ``weight_o`` (K,); vehicle pairs ``r_v`` (R, P, m) ``>= b_v`` (R, P) on ``a_i - a_j`` for
    ``(i, j)`` in ``pairs`` (two index arrays). The objective is strongly convex and piecewise
    quadratic: each Newton step solves one piece exactly and the backtracking keeps it a
    descent, so the active set settles in a few steps. Returns the commands and which
    constraints bind at them.
    """
    R, N, m = u0.shape
    I, J = pairs
    w_o = np.where(np.isfinite(b_o), weight_o, 0.0)
    b_o = np.where(np.isfinite(b_o), b_o, 0.0)
    w_v = params.vehicle_weight
    a = u0.copy()

    def evaluate(x, u, ro, bo, wo, rv, bv):
        gap_o = np.maximum(bo - np.einsum("rnkm,rnm->rnk", ro, x), 0.0) * (wo > 0)
        gap_v = np.maximum(bv - np.einsum("rpm,rpm->rp", rv, x[:, I] - x[:, J]), 0.0)
        f = 0.5 * (np.sum((x - u) ** 2, axis=(1, 2)) + np.sum(wo * gap_o ** 2, axis=(1, 2))
                   + w_v * np.sum(gap_v ** 2, axis=1))
        return f, gap_o, gap_v

    f, gap_o, gap_v = evaluate(a, u0, r_o, b_o, w_o, r_v, b_v)
    todo = np.arange(R)                          # rows not yet converged
    eye = np.eye(N * m)
    for _ in range(NEWTON_STEPS):
        x, u, ro, bo, wo, rv, bv = a[todo], u0[todo], r_o[todo], b_o[todo], w_o[todo], r_v[todo], b_v[todo]
        go, gv = gap_o[todo], gap_v[todo]
        # gradient: (a - u0) - sum_c w_c gap_c g_c
        pull = w_v * gv[..., None] * rv                                 # (n, P, m)
        g = (x - u) - np.einsum("rnk,rnkm->rnm", wo * go, ro)
        np.subtract.at(g, (slice(None), I), pull)
        np.add.at(g, (slice(None), J), pull)
        done = np.sum(g * g, axis=(1, 2)) < 1e-24 * (1.0 + np.sum(x * x, axis=(1, 2)))
        if done.all():
            break
        # Hessian: I + sum_c w_c g_c g_c^T over the constraints in force; pairs enter four blocks
        n = len(todo)
        H = np.zeros((n, N, N, m, m))
        Ho = np.einsum("rnk,rnki,rnkj->rnij", wo * (go > 0), ro, ro)
        H[:, np.arange(N), np.arange(N)] = Ho
        rr, pp = np.nonzero(gv > 0)
        if rr.size:
            blk = w_v * np.einsum("ri,rj->rij", rv[rr, pp], rv[rr, pp])
            i, j = I[pp], J[pp]
            np.add.at(H, (rr, i, i), blk)
            np.add.at(H, (rr, j, j), blk)
            np.add.at(H, (rr, i, j), -blk)
            np.add.at(H, (rr, j, i), -blk)
        H = H.transpose(0, 1, 3, 2, 4).reshape(n, N * m, N * m) + eye
        step = np.linalg.solve(H, g.reshape(n, N * m, 1)).reshape(n, N, m)
        step[done] = 0.0
        slope = np.sum(g * step, axis=(1, 2))
        alpha = np.ones(n)
        fo = f[todo]
        for _ in range(40):                      # backtracking: halve until the cost drops enough
            new = x - alpha[:, None, None] * step
            f_new, go_new, gv_new = evaluate(new, u, ro, bo, wo, rv, bv)
            bad = f_new > fo - 1e-4 * alpha * slope + 1e-14 * (1.0 + np.abs(fo))
            if not bad.any():
                break
            alpha = np.where(bad, 0.5 * alpha, alpha)
        a[todo], f[todo], gap_o[todo], gap_v[todo] = new, f_new, go_new, gv_new
        todo = todo[~done]
        if todo.size == 0:
            break
    return a, gap_o > 0, gap_v > 0
