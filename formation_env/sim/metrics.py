"""Episode metrics, computed from recorded arrays only (so they can be checked by hand).

Definitions (vehicles are discs of radius ``rv``; obstacles count only while present):

* obstacle clearance ``|p_i - c_k| - r_k - rv`` [m]; a **contact** while it is < 0.
  ``obstacle_collisions`` counts contact events (a vehicle–obstacle pair entering contact),
  ``vehicles_in_contact`` the distinct vehicles that ever touched an obstacle.
* vehicle clearance ``|p_i - p_j| - 2 rv``; ``vehicle_collisions`` counts pairs entering contact.
* formation error: per edge ``|(p_h - p_t) - (o_h - o_t)|``; ``formation_error_rms`` is the
  RMS over edges and steps, ``_peak`` the largest, ``_final`` the RMS over edges at the end.
* tracking error: ``|p_leader - p_ref|``, RMS and peak.
* ``recovery_time``: from the last step at which a vehicle is within ``near`` (1 m) of a
  present obstacle's surface (0 if never) until the RMS formation error falls below
  ``tol`` (0.05 m) for good; ``inf`` if it never does.
* ``control_effort``: ``sum_t sum_i |u_i|^2 dt`` [m^2/s^3].
* ``avoidance_share``: share of steps in which the obstacle task is in charge of a vehicle;
  ``saturation_share``: share of vehicle-steps with a command at the bound.
* ``max_command_jump``: the largest change of one vehicle's command from one step to the
  next, ``max |u_i,k - u_i,k-1|`` [m/s^2] over the steps after the first ``JUMP_SKIP`` (1 s,
  the start's own transient) — what behaviour cloning, residual RL and smoothness
  comparisons are poisoned by.
* an episode is **contact-free** (:func:`contact_free`) when both contact counts are zero: the
  share every table reports.
* ``reactivations``: how often a safety task takes charge again within
  ``REACTIVATION_WINDOW`` (1 s) of releasing it (chattering at the activation boundary),
  counted per vehicle and task (``task_active``; a pair of vehicles is a task of each); for a
  policy without tasks, per vehicle. One vehicle's tasks handing over to each other (an
  obstacle's task releases, a neighbour's takes charge) is no re-activation.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ArgumentTypeError, InvalidArgumentError

RECOVERY_TOL = 0.05  # [m] RMS formation error counted as "recovered"
NEAR = 1.0  # [m] clearance below which a vehicle is "at" an obstacle
JUMP_SKIP = 1.0  # [s] start-up time left out of max_command_jump
REACTIVATION_WINDOW = 1.0  # [s] a re-activation this soon after a release counts


def _entries(flag: np.ndarray) -> int:
    """Number of False -> True transitions along axis 0 (a True first step counts)."""
    f = flag.astype(np.int8)
    return int(f[0].sum() + np.clip(np.diff(f, axis=0), 0, None).sum())


def compute_metrics(*, t, p, u, p_ref_leader, formation, vehicle_radius, obs_p, obs_r,
                    obs_present, safety_active, saturated, dt, task_active=None) -> dict[str, float]:
    """Metrics of one episode.

    Parameters
    ----------
    t : (S+1,) times; p : (S+1, N, m) positions; u : (S, N, m) commands.
    p_ref_leader : (S+1, m) the leader's nominal reference position.
    formation : Formation; vehicle_radius : float
    obs_p : (S+1, K, m); obs_r : (K,); obs_present : (S+1, K)
    safety_active, saturated : (S, N) bool; dt : float
    task_active : (S, N, T) bool or None
        Each vehicle's tasks (``None``: ``safety_active`` as one task per vehicle).
    """
    out: dict[str, float] = {}
    K = obs_r.shape[0]
    if K:
        dist = np.linalg.norm(p[:, :, None, :] - obs_p[:, None, :, :], axis=-1)
        clear = dist - obs_r - vehicle_radius
        clear = np.where(obs_present[:, None, :], clear, np.inf)
        contact = clear < 0
        out["obstacle_collisions"] = _entries(contact)
        out["vehicles_in_contact"] = int(contact.any(axis=(0, 2)).sum())
        out["min_obstacle_clearance"] = float(clear.min())
        near = np.flatnonzero((clear < NEAR).any(axis=(1, 2)))
        t_last = float(t[near[-1]]) if near.size else float(t[0])
    else:
        out["obstacle_collisions"] = 0
        out["vehicles_in_contact"] = 0
        out["min_obstacle_clearance"] = math.inf
        t_last = float(t[0])
    N = p.shape[1]
    if N > 1:
        iu = np.triu_indices(N, 1)
        dv = np.linalg.norm(p[:, iu[0]] - p[:, iu[1]], axis=-1)            # each pair once
        out["vehicle_collisions"] = _entries(dv < 2 * vehicle_radius)
        out["min_vehicle_clearance"] = float(dv.min() - 2 * vehicle_radius)
    else:
        out["vehicle_collisions"] = 0
        out["min_vehicle_clearance"] = math.inf
    if formation.edges:
        fe = formation.shape_error(p)                          # (S+1, q)
        per_step = np.sqrt(np.mean(fe ** 2, axis=1))
        out["formation_error_rms"] = float(np.sqrt(np.mean(fe ** 2)))
        out["formation_error_peak"] = float(fe.max())
        out["formation_error_final"] = float(per_step[-1])
        after = t >= t_last
        bad = np.flatnonzero(after & (per_step >= RECOVERY_TOL))
        if bad.size == 0:
            out["recovery_time"] = 0.0
        elif bad[-1] == len(t) - 1:
            out["recovery_time"] = math.inf
        else:
            out["recovery_time"] = float(t[bad[-1] + 1] - t_last)
    else:
        for k in ("formation_error_rms", "formation_error_peak", "formation_error_final",
                  "recovery_time"):
            out[k] = 0.0
    track = np.linalg.norm(p[:, formation.leader] - p_ref_leader, axis=-1)
    out["tracking_error_rms"] = float(np.sqrt(np.mean(track ** 2)))
    out["tracking_error_peak"] = float(track.max())
    out["control_effort"] = float(np.sum(u ** 2) * dt)
    out["avoidance_share"] = float(safety_active.any(axis=1).mean()) if safety_active.size else 0.0
    out["saturation_share"] = float(saturated.mean()) if saturated.size else 0.0
    out["max_command_jump"] = command_jump(u, t, JUMP_SKIP)
    out["reactivations"] = reactivations(safety_active if task_active is None else task_active, t,
                                         REACTIVATION_WINDOW)
    return out


def contact_free(metrics) -> bool:
    """Whether an episode touched nothing: no vehicle–obstacle and no vehicle–vehicle contact.

    ``metrics`` is what :func:`compute_metrics` returns, a suite row, or anything else that
    maps ``obstacle_collisions`` and ``vehicle_collisions`` to counts.
    """
    if not hasattr(metrics, "keys"):
        raise ArgumentTypeError(f"contact_free needs an episode's metrics (a mapping), got {type(metrics).__name__}")
    missing = [k for k in ("obstacle_collisions", "vehicle_collisions") if k not in metrics]
    if missing:
        raise InvalidArgumentError(f"contact_free needs the metrics {missing}, which these lack (they hold "
                                   f"{sorted(metrics.keys())})")
    return bool(metrics["obstacle_collisions"] == 0 and metrics["vehicle_collisions"] == 0)


def command_jump(u: np.ndarray, t: np.ndarray, skip: float = JUMP_SKIP) -> float:
    """``max |u_i,k - u_i,k-1|`` over vehicles i and steps k with ``t_k >= skip`` (0 if none)."""
    if u.shape[0] < 2:
        return 0.0
    jump = np.linalg.norm(np.diff(u, axis=0), axis=-1)              # (S-1, N): step k+1 against k
    later = t[1:u.shape[0]] >= skip - 1e-9
    return float(jump[later].max()) if later.any() and jump.size else 0.0


def reactivations(active: np.ndarray, t: np.ndarray, window: float = REACTIVATION_WINDOW) -> int:
    """Activations (False -> True of ``active``) within ``window`` [s] of the same task's last release.

    ``active`` is (S, N) (one task per vehicle) or (S, N, T) (each vehicle's T tasks).
    """
    count = 0
    a = active.astype(np.int8).reshape(active.shape[0], -1)        # (S, tasks)
    edges = np.diff(a, axis=0)                                      # +1: takes charge at k+1, -1: releases
    # only a task that both releases and takes charge can re-activate
    for i in np.flatnonzero((edges == 1).any(axis=0) & (edges == -1).any(axis=0)):
        on = np.flatnonzero(edges[:, i] == 1) + 1
        off = np.flatnonzero(edges[:, i] == -1) + 1
        for k in on:
            before = off[off < k]
            if before.size and t[k] - t[before[-1]] < window - 1e-9:
                count += 1
    return count


#: Display order and units for tables.
METRIC_UNITS = {
    "obstacle_collisions": "", "vehicles_in_contact": "", "min_obstacle_clearance": "m",
    "vehicle_collisions": "", "min_vehicle_clearance": "m", "formation_error_rms": "m",
    "formation_error_peak": "m", "formation_error_final": "m", "tracking_error_rms": "m",
    "tracking_error_peak": "m", "recovery_time": "s", "control_effort": "m²/s³",
    "avoidance_share": "", "saturation_share": "", "max_command_jump": "m/s²", "reactivations": "",
}
