r"""Null-space-based behavioural control (thesis Sec. 5.5), made consistent for double integrators.

Two layers share the task below: the default, smooth one (``NSBParams(activation="smooth")``,
:mod:`formation_env.control.nsb_smooth`: the tasks as constraints of one small QP, in charge
exactly while the nominal breaks them) and the switched one this module describes
(``activation="switched"``: an activation circle, a hysteresis band, a primary task).

The thesis writes the obstacle task at velocity level and adds its output to an
acceleration command. Here the task is written at acceleration level instead. For a vehicle
at ``p`` with velocity ``v`` and an obstacle at ``p_o`` moving at constant ``v_o``:

.. math::
    q = p - p_o,\ \sigma = |q|,\ \hat r = q / \sigma,\ \dot\sigma = \hat r^T \dot q,\quad
    \ddot\sigma = \hat r^T a + (|\dot q|^2 - \dot\sigma^2) / \sigma .

The task asks ``sigma`` to behave like a damped spring toward the safety radius ``d``:
``sigma_dd* = k_p (d - sigma) - k_d sigma_d``. With ``J = r^T`` (``J^+ = r``, null-space
projector ``N = I - r r^T``) the command is

.. math::
    a = J^+ \left(k_p (d - \sigma) - k_d \dot\sigma - \frac{|\dot q|^2 - \dot\sigma^2}{\sigma}\right)
        + N u_{nom},

i.e. the radial part is exactly the task, the tangential part is the nominal (Nash)
command, the secondary task projected onto the null space of the primary one.

**Several active obstacles.** Stacking their Jacobians fixes the acceleration completely
in the plane, and a vehicle in the wedge between two overlapping safety circles stops
there for good (a local minimum). Instead, the obstacle whose circle is most violated is
the primary task (an equality, as above); the vehicle slides round it away from the nearest
other active obstacle, and the tasks of the other active obstacles and of every other
"hard" obstacle in reach (the real ones, as against other vehicles: the primary task can
push a vehicle into one the nominal command left alone) are inequalities
``r_j^T a >= sigma_dd*_j``, met by sliding further along the primary's tangent; those that
bind count as active. Only where sliding cannot meet them all are
all tasks stacked as equalities (``J^+`` the pseudo-inverse).

**When the task is in charge** (a set-based reading of the thesis's switching rule). It is
active when the obstacle is present, the vehicle is inside the activation circle, and the
nominal command conflicts with the task (its radial acceleration is below the task's).
Because the task and the nominal agree at the release point, the command is continuous
there. The activation circle is the safety circle widened by the distance the vehicle
closes in ``lookahead`` seconds: ``sigma < d + lookahead * max(0, -sigma_d)``. With the
default ``lookahead = 2 / k_d`` (= 1 / omega for the critically damped loop) a vehicle that
closes in at any speed settles onto the safety circle without overshoot, instead of sinking
into it by ``|sigma_d| / (e omega)`` as it would if activated at ``d``. Once active, the task
stays in charge up to ``(1 + hysteresis)`` times that radius: the band stops chattering.

**Head-on deadlock.** When the nominal command points straight at the obstacle, its
projection vanishes and the vehicle would stall on the circle. While a task is active the
vehicle keeps a side (chosen when it activates: the side its velocity relative to the
obstacle already passes on, so that vehicles on the same side of an obstacle go round it
the same way; else the side of the nominal's tangential component; else +90 degrees) and its tangential
acceleration is at least ``min_slide`` times the nominal's inward push.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .._validate import flag, positive
from ..errors import InvalidArgumentError
from .nsb_smooth import smooth_command

LEVELS = ("acceleration", "thesis")
ACTIVATIONS = ("smooth", "switched")


@dataclass(frozen=True)
class NSBParams:
    """Gains of the obstacle task.

    Parameters
    ----------
    k_p : float
        Radial stiffness [1/s^2]. The thesis's Lambda_o = 0.01 (velocity level) pushes out
        almost nothing; the default 4 with ``k_d = 4`` is a critically damped radial loop
        with a natural frequency of 2 rad/s.
    k_d : float
        Radial damping [1/s].
    hysteresis : float
        Release band as a fraction of the safety radius.
    min_slide : float
        Deadlock escape: least tangential acceleration as a multiple of the inward push.
    lookahead : float or None
        Widening of the activation circle per unit closing speed [s]; ``None`` means
        ``2 / k_d``.
    activation : {"smooth", "switched"}
        ``"smooth"`` (default): the tasks are barrier constraints of one small QP, in charge
        exactly while the nominal would break them; the command is continuous in the state
        (:mod:`formation_env.control.nsb_smooth`; ``hysteresis`` and ``lookahead`` unused,
        ``min_slide`` scales the push by how far the nominal breaks the constraint).
        ``"switched"``: the activation circle, hysteresis band and primary-task resolution of
        this module's docstring (release 0.1's law; the command jumps where a task takes charge).
    obstacle_weight, vehicle_weight : float
        Smooth layer: weights of a broken obstacle or vehicle constraint in its QP, as
        multiples of the squared change of the command. Large means nearly hard (a single
        broken constraint is met up to ``1 / (1 + weight)`` of the shortfall); where
        constraints conflict, the lighter ones (other vehicles) give way.
    enclose_clusters : bool
        Smooth layer: where safety circles overlap, add the circle enclosing the cluster as a
        constraint of weight ``vehicle_weight`` and push round it instead of round its members,
        so that no vehicle is held in the wedge between two of them.
    cluster_gap : float
        Smooth layer: safety circles less than this apart [m] count as overlapping, so the
        team goes round them as one instead of squeezing into the gap (none of a formation's
        vehicles fits a gap much narrower than their spacing).
    team_sides : bool
        Smooth layer: the whole team goes round a cluster's enclosing circle on one side (the
        one its vehicles already keep, else the one most of them would pick), so that two
        vehicles pressed together are never pushed into each other.
    level : {"acceleration", "thesis"}
        ``"acceleration"``: the task at acceleration level (the module docstring).
        ``"thesis"``: the thesis's eq. 36 read literally, its velocity-level task output
        ``J^+ k_p (d - sigma)`` used as the radial acceleration (no damping, no centripetal
        term; ``k_d`` unused): with the thesis's ``Lambda_o = 0.01`` as ``k_p`` vehicles sink
        deep into the safety circle (the failure the design notes describe).
    """

    k_p: float = 4.0
    k_d: float = 4.0
    hysteresis: float = 0.2
    min_slide: float = 0.5
    lookahead: float | None = None
    level: str = "acceleration"
    activation: str = "smooth"
    obstacle_weight: float = 1e4
    enclose_clusters: bool = True
    cluster_gap: float = 0.5
    vehicle_weight: float = 1e2
    team_sides: bool = True

    def __post_init__(self) -> None:
        for name in ("k_p", "k_d", "obstacle_weight", "vehicle_weight"):
            positive(name, getattr(self, name))
        positive("hysteresis", self.hysteresis, allow_zero=True)
        positive("min_slide", self.min_slide, allow_zero=True)
        positive("cluster_gap", self.cluster_gap, allow_zero=True)
        if self.lookahead is not None:
            positive("lookahead", self.lookahead, allow_zero=True)
        flag("enclose_clusters", self.enclose_clusters)
        flag("team_sides", self.team_sides)
        if self.activation not in ACTIVATIONS:
            raise InvalidArgumentError(f"activation must be one of {ACTIVATIONS}, got {self.activation!r}")
        if self.level not in LEVELS:
            raise InvalidArgumentError(f"level must be one of {LEVELS}, got {self.level!r}")

    @property
    def lookahead_s(self) -> float:
        """The look-ahead in use [s]."""
        return 2.0 / self.k_d if self.lookahead is None else float(self.lookahead)


def _tangent(r_hat: np.ndarray, u_nom: np.ndarray) -> np.ndarray:
    """A unit tangent to the circle at every (vehicle, obstacle) pair, shape like r_hat."""
    m = r_hat.shape[-1]
    if m == 2:
        return np.stack([-r_hat[..., 1], r_hat[..., 0]], axis=-1)
    if m == 1:
        return np.zeros_like(r_hat)
    # m = 3: along the nominal's tangential part, else perpendicular to r and z (or x)
    u = np.broadcast_to(u_nom, r_hat.shape)
    t = u - np.sum(u * r_hat, -1, keepdims=True) * r_hat
    fallback = np.cross(r_hat, np.array([0.0, 0.0, 1.0]))
    fallback = np.where(np.linalg.norm(fallback, axis=-1, keepdims=True) < 1e-6,
                        np.cross(r_hat, np.array([1.0, 0.0, 0.0])), fallback)
    t = np.where(np.linalg.norm(t, axis=-1, keepdims=True) < 1e-9, fallback, t)
    return t / np.linalg.norm(t, axis=-1, keepdims=True)


def nsb_command(p, v, u_nom, obs_p, obs_v, obs_present, safety_radius, active_prev, side_prev,
                params: NSBParams, *, vehicle_distance: float | None = None):
    """NSB acceleration of every vehicle against every obstacle, batched.

    Parameters
    ----------
    p, v, u_nom : ndarray (B, N, m)
        Positions, velocities and nominal (Nash) accelerations.
    obs_p, obs_v : ndarray (B, K, m)
        Obstacle positions and velocities.
    obs_present : ndarray (B, K) of bool
        Whether each obstacle is there.
    safety_radius : ndarray (B, K)
        d of every obstacle [m].
    active_prev, side_prev : ndarray (B, N, K + V)
        Which tasks were active the step before, and their chosen side (+1, -1; 0 if none);
        V = N with ``vehicle_distance``, else 0.
    params : NSBParams
    vehicle_distance : float, optional
        If given, every other vehicle is an obstacle too (task index K + j for vehicle j),
        with this safety distance between centres. Real obstacles stay hard constraints
        against these tasks (see the module docstring).

    Returns
    -------
    a : ndarray (B, N, m)
        Commanded accelerations.
    active, side : ndarray (B, N, K + V)
        Updated task states (feed them back next step).
    """
    if params.activation == "smooth":
        return smooth_command(p, v, u_nom, obs_p, obs_v, obs_present, safety_radius, side_prev, params,
                              vehicle_distance=vehicle_distance, tangent=_tangent)
    B, N, m = p.shape
    K = obs_p.shape[1]
    V = N if vehicle_distance is not None else 0
    a = u_nom.copy()
    active = np.zeros((B, N, K + V), bool)
    side = np.zeros((B, N, K + V))
    if K + V == 0:
        return a, active, side
    # prefilter: a (vehicle, obstacle) pair goes through the full computation only if it is in
    # reach (sigma < reach (1 + h): the zone test below) or its task was active; computed axis
    # by axis. Every other pair is certainly inactive, so dropping it changes nothing.
    pair = active_prev.copy()
    xp = [np.ascontiguousarray(p[:, :, i]) for i in range(m)]
    xv = [np.ascontiguousarray(v[:, :, i]) for i in range(m)]
    if K:
        near = _in_reach([x[:, :, None] - obs_p[:, None, :, i] for i, x in enumerate(xp)],
                         [x[:, :, None] - obs_v[:, None, :, i] for i, x in enumerate(xv)],
                         safety_radius[:, None, :], params)
        pair[:, :, :K] |= near & obs_present[:, None, :]
    if V:  # each pair of vehicles once; x @ D gives x_i - x_j exactly (D holds +1, -1, 0)
        D = _pair_difference(N)
        near = _in_reach([x @ D for x in xp], [x @ D for x in xv], vehicle_distance, params)
        if near.any():
            I, J = np.triu_indices(N, 1)
            pair[:, I, K + J] |= near
            pair[:, J, K + I] |= near
    flat_pair = pair.reshape(B * N, K + V)
    rows = np.flatnonzero(flat_pair.any(axis=1))
    if rows.size == 0:
        return a, active, side
    b, i = rows // N, rows % N
    # the candidate tasks of each row first, padded to the largest count (padding absent)
    cm = flat_pair[rows]
    kc = int(cm.sum(axis=1).max())
    slot = np.argsort(~cm, axis=1, kind="stable")[:, :kc]                         # (R, kc)
    valid = np.take_along_axis(cm, slot, axis=1)
    bb = b[:, None]
    # gathered straight from per-batch tables (obstacles, then vehicles): no (R, K + V, m) copies
    all_p = np.concatenate([obs_p, p], axis=1) if V else obs_p
    all_v = np.concatenate([obs_v, v], axis=1) if V else obs_v
    hard = slot < K
    k_obs = np.minimum(slot, K - 1) if K else slot
    if K:
        pres = np.where(hard, obs_present[bb, k_obs], slot - K != i[:, None])
        d = np.where(hard, safety_radius[bb, k_obs], float(vehicle_distance or 0.0))
    else:
        pres, d = slot - K != i[:, None], np.full(slot.shape, float(vehicle_distance))
    prev = active_prev.reshape(B * N, K + V)[rows]
    prev_side = side_prev.reshape(B * N, K + V)[rows]
    out, act, sd = _nsb_rows(p.reshape(B * N, m)[rows], v.reshape(B * N, m)[rows],
                             u_nom.reshape(B * N, m)[rows], all_p[bb, slot], all_v[bb, slot], pres & valid, d,
                             np.take_along_axis(prev, slot, axis=1), np.take_along_axis(prev_side, slot, axis=1),
                             params, hard, cm.sum(axis=1))
    a.reshape(B * N, m)[rows] = out
    full_act = np.zeros((rows.size, K + V), bool)
    full_side = np.zeros((rows.size, K + V))
    np.put_along_axis(full_act, slot, act & valid, axis=1)
    np.put_along_axis(full_side, slot, np.where(valid, sd, 0.0), axis=1)
    active.reshape(B * N, K + V)[rows] = full_act
    side.reshape(B * N, K + V)[rows] = full_side
    return a, active, side


def _in_reach(dq, dv, d, params: NSBParams) -> np.ndarray:
    """``sigma < (d + lookahead max(0, closing speed)) (1 + hysteresis)`` from per-axis differences."""
    s2 = dq[0] * dq[0]
    qv = dq[0] * dv[0]
    for x, y in zip(dq[1:], dv[1:], strict=True):
        s2 += x * x
        qv += x * y
    # sigma < (d + L max(0, -qv / sigma)) (1 + h)  <=>  sigma^2 < (1 + h)(d sigma + L max(0, -qv))
    rhs = np.maximum(-qv, 0.0)
    rhs *= params.lookahead_s
    rhs += d * np.sqrt(s2)
    rhs *= 1.0 + params.hysteresis
    return s2 < rhs


@functools.lru_cache(maxsize=16)
def _pair_difference(N: int) -> np.ndarray:
    """(N, pairs) matrix: column (i < j) is +1 at i and -1 at j."""
    I, J = np.triu_indices(N, 1)
    D = np.zeros((N, len(I)))
    D[I, np.arange(len(I))] = 1.0
    D[J, np.arange(len(I))] = -1.0
    D.setflags(write=False)
    return D


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Dot product over the last (short) axis, written out term by term (order fixed)."""
    out = x[..., 0] * y[..., 0]
    for i in range(1, x.shape[-1]):
        out = out + x[..., i] * y[..., i]
    return out


def _nsb_rows(p, v, u_nom, obs_p, obs_v, present, d, active_prev, side_prev, params: NSBParams, hard, width):
    """The NSB command of R vehicles (rows) against their K obstacles.

    ``p, v, u_nom``: (R, m); ``obs_p, obs_v``: (R, K, m); ``present, d, active_prev,
    side_prev, hard``: (R, K) (``hard``: a real obstacle, not another vehicle); ``width`` (R,):
    how many of a row's K slots are its own candidates (the rest pad it to the batch's widest
    row). Returns the command (R, m), active (R, K) and side (R, K).
    """
    R, K = present.shape
    q = p[:, None, :] - obs_p                                       # (R, K, m)
    sigma = np.sqrt(_dot(q, q))
    safe = np.maximum(sigma, 1e-12)
    # at the centre itself (a vehicle and itself, when vehicles are obstacles) any unit
    # direction will do: the pair is absent, but its numbers must stay finite
    e_x = np.zeros(q.shape[-1])
    e_x[0] = 1.0
    r_hat = np.where((sigma > 1e-12)[..., None], q / safe[..., None], e_x)
    qd = v[:, None, :] - obs_v
    sigma_d = _dot(r_hat, qd)
    centripetal = np.maximum(_dot(qd, qd) - sigma_d ** 2, 0.0) / safe
    if params.level == "thesis":   # eq. 36 literally: the velocity-level output as an acceleration
        required = params.k_p * (d - sigma)
    else:
        required = params.k_p * (d - sigma) - params.k_d * sigma_d - centripetal  # r^T a wanted
    u_b = u_nom[:, None, :]
    radial_nom = _dot(r_hat, u_b)
    reach = d + params.lookahead_s * np.maximum(-sigma_d, 0.0)
    zone = present & ((sigma < reach) | (active_prev & (sigma < reach * (1.0 + params.hysteresis))))
    act = zone & (radial_nom < required)

    tangent = _tangent(r_hat, u_b)
    tang_nom = _dot(tangent, u_b)
    tang_rel = _dot(tangent, qd)
    fresh = np.where(np.abs(tang_rel) > 1e-3, np.sign(tang_rel),
                     np.where(np.abs(tang_nom) > 1e-9, np.sign(tang_nom), 1.0))
    sd = np.where(act, np.where(active_prev & (side_prev != 0), side_prev, fresh), 0.0)
    out = u_nom.copy()
    busy = np.flatnonzero(act.any(axis=1))
    if busy.size == 0:
        return out, act, sd
    sub = lambda x: x[busy]  # noqa: E731
    a_busy, act_busy, sd_busy = _resolve(sub(u_nom), sub(act), sub(zone), sub(r_hat), sub(tangent),
                                         sub(required), sub(sigma) - sub(d), sub(sd), params, sub(hard),
                                         sub(np.asarray(width)))
    out[busy], act[busy], sd[busy] = a_busy, act_busy, sd_busy
    return out, act, sd


def _resolve(u, act, near, rh, tg, x, gap, sd, params: NSBParams, hard, width):
    """Commands of the vehicles with at least one active task (see the module docstring)."""
    n, K = act.shape
    R = np.arange(n)
    # primary task: the obstacle whose circle is most violated
    k1 = np.argmin(np.where(act, gap, np.inf), axis=1)
    r1, t1, x1 = rh[R, k1], tg[R, k1], x[R, k1]
    # every other hard obstacle in reach counts: one the nominal did not conflict with can
    # still be pushed into by the primary task
    others = (act | (near & hard)) & (np.arange(K) != k1[:, None])
    # between two obstacles, slide round the primary away from the nearest other one
    # (out of the wedge between them: the local minimum of stacked tasks)
    rivals = act & (np.arange(K) != k1[:, None])
    j = np.argmin(np.where(rivals, gap, np.inf), axis=1)
    away = np.sign(_dot(t1, rh[R, j]))
    s1 = np.where(rivals.any(axis=1) & (away != 0), away, sd[R, k1])
    sd = sd.copy()
    sd[R, k1] = s1
    # deadlock escape: at least min_slide x inward push along the kept side
    inward = np.maximum(-_dot(r1, u), 0.0)
    boost = np.maximum(params.min_slide * inward - s1 * _dot(t1, u), 0.0)
    u = u + (boost * s1)[:, None] * t1
    out = r1 * x1[:, None] + u - r1 * _dot(r1, u)[:, None]
    # the other active tasks as inequalities r_j^T a >= x_j, met by sliding further along t1
    slack = _dot(rh, out[:, None, :]) - x
    helps = s1[:, None] * _dot(rh, t1[:, None, :])
    binding = others & (slack < 0)
    fix = binding & (helps > 1e-6)
    beta = np.where(fix, -slack / np.where(fix, helps, 1.0), 0.0).max(axis=1)
    out = out + (beta * s1)[:, None] * t1
    still = (others & (_dot(rh, out[:, None, :]) - x < -1e-9)).any(axis=1)
    act = act | binding
    if still.any():  # sliding cannot meet them all: every task as an equality (stacked)
        # on each row's own slots only: the pseudo-inverse of a matrix padded with zero rows is
        # the same in exact arithmetic but not in rounding, and a row's padding depends on the
        # batch it is in (the same row alone or in a batch must give the same command)
        idx = np.flatnonzero(still)
        for w in np.unique(width[idx]):
            g = idx[width[idx] == w]
            J = np.where(act[g, :w, None], rh[g, :w], 0.0)
            xs = np.where(act[g, :w], x[g, :w], 0.0)
            us = u[g]
            out[g] = np.einsum("rmk,rk->rm", np.linalg.pinv(J), xs - np.einsum("rkm,rm->rk", J, us)) + us
    return out, act, sd
