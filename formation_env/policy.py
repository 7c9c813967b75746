"""The reference controller: receding-horizon Nash formation keeping with NSB avoidance.

``u = u_ref - K (z - z_d)`` with the constant receding-horizon gain K of the formation game
(:mod:`formation_env.game`), then the obstacle layer of :mod:`formation_env.nsb`:

* ``avoid="none"``: the Nash command alone.
* ``avoid="all"``: every vehicle runs NSB on its own command; the formation gives way
  during the avoidance and recovers after it (thesis Fig. 7.6 onwards). The other vehicles
  are obstacles of this layer too, with safety distance ``scenario.vehicle_safety_distance``
  (centre to centre): vehicles pushed aside by an obstacle would otherwise run into each
  other, which the thesis's obstacle task does not cover.
* ``avoid="leader"``: NSB shapes the formation's reference, the point every slot follows,
  with the leader's safety radius ``d = leader_safety_factor * r``. The whole team then
  moves around the obstacle and keeps its shape (thesis Figs. 7.2 and 7.5). Pushing only the
  leader's command would not do: the Nash followers expect the leader to return to its
  reference and drive straight on.

The policy keeps a little memory between calls: the hysteresis flags and kept sides of the
obstacle tasks and, in leader mode, the shaped reference. It is advanced by the time stored
in the state: a call at a later time advances it, a call at the same time repeats the last
step (calls are idempotent), a call at an earlier time restarts that batch row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dynamics import step as zoh_step
from .errors import InvalidArgumentError
from .game import FormationGame
from .nsb import NSBParams, nsb_command
from .state import StateLayout

AVOID_MODES = ("all", "leader", "none")

#: Return of the shaped reference to the nominal one in leader mode: natural frequency
#: about 0.32 rad/s, critically damped: slow, so the back rows clear the obstacle too.
SHAPER_GAINS = (0.1, 2 * 0.1 ** 0.5)


@dataclass(frozen=True)
class PolicyStep:
    """Everything one call computes, batched (B, ...).

    Attributes
    ----------
    u : (B, N, m) commanded accelerations [m/s^2] (after saturation, if any)
    u_nash : (B, N, m) the Nash formation command alone
    nsb_active : (B, N) whether the obstacle task is in charge of each vehicle (in leader
        mode the leader's row says whether it shapes the formation's reference)
    saturated : (B, N) whether a command hit ±u_max
    """

    u: np.ndarray
    u_nash: np.ndarray
    nsb_active: np.ndarray
    saturated: np.ndarray


class NashNSBBCPolicy:
    """Receding-horizon Nash formation control with null-space-based obstacle avoidance.

    Parameters
    ----------
    scenario : Scenario
        Supplies the formation, the game weights, dt, the horizon and the avoidance
        parameters.
    avoid : {"all", "leader", "none"}, optional
        Who avoids obstacles; the scenario's default when omitted.
    nsb : NSBParams, optional
        Gains of the obstacle task; the scenario's when omitted.
    saturate : bool, optional
        Clip commands component-wise to ``±scenario.u_max`` (the actuator limit and the
        action space of the environments). Default True.

    Notes
    -----
    ``policy(state)`` maps the global state (:mod:`formation_env.state`) to accelerations:
    ``(state_dim,) -> (N, m)`` and ``(B, state_dim) -> (B, N, m)``.
    """

    def __init__(self, scenario, avoid: str | None = None, *, nsb: NSBParams | None = None,
                 saturate: bool = True) -> None:
        avoid = scenario.avoid if avoid is None else avoid
        if avoid not in AVOID_MODES:
            raise InvalidArgumentError(f"avoid must be one of {AVOID_MODES}, got {avoid!r}")
        if nsb is not None and not isinstance(nsb, NSBParams):
            raise TypeError(f"nsb must be an NSBParams, got {type(nsb).__name__}")
        self.scenario = scenario
        self.avoid = avoid
        self.nsb = scenario.nsb if nsb is None else nsb
        self.saturate = bool(saturate)
        f = scenario.formation
        self.game = FormationGame(f, scenario.horizon, leader_weight=scenario.leader_weight,
                                  leader_terminal_weight=scenario.leader_terminal_weight,
                                  control_weight=scenario.control_weight)
        sol = self.game.solve()
        self._K2 = sol.gain_axis                             # (N, 2N), per axis
        self.layout = StateLayout(f.n_vehicles, f.dim, scenario.n_obstacle_slots)
        if avoid == "leader":
            self._factor, self._margin = scenario.leader_safety_factor, scenario.leader_safety_margin
        else:
            self._factor, self._margin = scenario.safety_factor, scenario.safety_margin
        self._mem: dict | None = None

    @property
    def gain(self) -> np.ndarray:
        """K, shape (N m, 2 N m): ``u = u_ref - K (z - z_d)``, z = [p_0, v_0, p_1, ...]."""
        return self.game.gain()

    def reset(self) -> None:
        """Forget the memory of every batch row."""
        self._mem = None

    def __call__(self, state) -> np.ndarray:
        arr, batched = self.layout.validate(state)
        u = self._act(arr).u
        return u if batched else u[0]

    def act(self, state) -> PolicyStep:
        """Like calling the policy, but return every intermediate signal (always batched)."""
        arr, _ = self.layout.validate(state)
        return self._act(arr)

    # ------------------------------------------------------------------ internals
    def _memory(self, t: np.ndarray) -> dict:
        """Memory for this call's rows: advanced, repeated or restarted by time (see module)."""
        B, N, K, m = t.shape[0], self.layout.n, self.layout.k, self.layout.m
        K_all = K + N  # all mode: the obstacles, then the vehicles
        fresh = {
            "t": np.full(B, -np.inf), "dp": np.zeros((B, m)), "dv": np.zeros((B, m)),
            "da": np.zeros((B, m)), "active_in": np.zeros((B, N, K_all), bool),
            "side_in": np.zeros((B, N, K_all)), "active_out": np.zeros((B, N, K_all), bool),
            "side_out": np.zeros((B, N, K_all)), "ref_active_in": np.zeros((B, 1, K), bool),
            "ref_side_in": np.zeros((B, 1, K)), "ref_active_out": np.zeros((B, 1, K), bool),
            "ref_side_out": np.zeros((B, 1, K)),
        }
        mem = self._mem
        if mem is None or mem["t"].shape[0] != B:
            mem = fresh
        restart = t < mem["t"]
        advance = t > mem["t"]
        if restart.any():
            new = {k: np.where(batch_mask(restart, v), fresh[k], v) for k, v in mem.items()}
        else:
            new = dict(mem)
        adv = advance & ~restart & np.isfinite(new["t"])
        if adv.all():  # the usual case: every row one step on; the outputs become inputs
            if self.avoid == "leader":
                dt = (t - new["t"])[:, None]
                new["dp"], new["dv"] = zoh_step(new["dp"], new["dv"], new["da"], dt)
            for key in ("active", "side", "ref_active", "ref_side"):
                new[key + "_in"] = new[key + "_out"]
            new["t"] = t.copy()
            return new
        if adv.any():
            dt = np.where(adv, t - np.where(np.isfinite(new["t"]), new["t"], t), 0.0)[:, None]
            dp, dv = zoh_step(new["dp"], new["dv"], new["da"], dt)
            new["dp"] = np.where(adv[:, None], dp, new["dp"])
            new["dv"] = np.where(adv[:, None], dv, new["dv"])
        for key in ("active", "side", "ref_active", "ref_side"):
            new[key + "_in"] = np.where(batch_mask(adv, new[key + "_in"]), new[key + "_out"], new[key + "_in"])
        new["t"] = t.copy()
        return new

    def _act(self, arr: np.ndarray) -> PolicyStep:
        s = self.layout.unpack(arr)
        mem = self._memory(s["t"])
        d = self._factor * s["obs_r"] + self._margin
        a_ref, e = s["a_ref"], s["e"]
        if self.avoid == "leader":
            ld = self.scenario.formation.leader
            kp, kd = SHAPER_GAINS
            a_nom = a_ref - kp * mem["dp"] - kd * mem["dv"]
            p_r = s["p_d"][:, ld] + mem["dp"]
            v_r = s["v_d"][:, ld] + mem["dv"]
            a_r, act_r, side_r = nsb_command(p_r[:, None], v_r[:, None], a_nom[:, None], s["obs_p"],
                                             s["obs_v"], s["obs_present"], d, mem["ref_active_in"],
                                             mem["ref_side_in"], self.nsb)
            a_r = a_r[:, 0]
            mem["da"] = a_r - a_ref
            mem["ref_active_out"], mem["ref_side_out"] = act_r, side_r
            shift = np.stack([mem["dp"], mem["dv"]], axis=1)[:, None]     # (B, 1, 2, m)
            e = e - shift
            a_ref = a_r
        B, N, m = e.shape[0], e.shape[1], e.shape[3]
        # u_nash = a_ref - K e per axis, as a stacked product (N, 2N) @ (B, 2N, m): every row is
        # one small product of the same shape, so it comes out the same for any batch size (a
        # single (B m, 2N) @ (2N, N) product does not)
        u_nash = a_ref[:, None, :] - np.matmul(self._K2, e.reshape(B, 2 * N, m))
        nsb_active = np.zeros(u_nash.shape[:2], bool)
        u = u_nash
        if self.avoid == "all":
            # the obstacles, then every other vehicle as an obstacle too
            u, act, side = nsb_command(s["p"], s["v"], u_nash, s["obs_p"], s["obs_v"], s["obs_present"], d,
                                       mem["active_in"], mem["side_in"], self.nsb,
                                       vehicle_distance=self.scenario.vehicle_safety_distance)
            mem["active_out"], mem["side_out"] = act, side
            nsb_active = act.any(axis=2)
        elif self.avoid == "leader":
            nsb_active[:, self.scenario.formation.leader] = mem["ref_active_out"].any(axis=(1, 2))
        saturated = np.zeros_like(nsb_active)
        if self.saturate:
            lim = self.scenario.u_max
            saturated = (np.abs(u) > lim).any(axis=2)
            u = np.clip(u, -lim, lim)
        self._mem = mem
        return PolicyStep(u=u, u_nash=u_nash, nsb_active=nsb_active, saturated=saturated)


def batch_mask(mask: np.ndarray, like: np.ndarray) -> np.ndarray:
    """A (B,) mask shaped to broadcast against an array with a leading batch axis."""
    return mask.reshape(mask.shape + (1,) * (np.ndim(like) - 1))
