"""The reference controller: receding-horizon Nash formation keeping with NSB avoidance.

``u = u_ref - K (z - z_d)`` with the constant receding-horizon gain K of the formation game
(:mod:`formation_env.control.game`), then the obstacle layer of :mod:`formation_env.control.nsb`:

* ``avoid="none"``: the Nash command alone.
* ``avoid="all"``: every vehicle's command goes through the NSB layer; the formation gives
  way during the avoidance and recovers after it (thesis Fig. 7.6 onwards). The other
  vehicles are obstacles of this layer too, with safety distance
  ``params.vehicle_safety_distance`` (centre to centre): vehicles pushed aside by an obstacle
  would otherwise run into each other, which the thesis's obstacle task does not cover. By
  default the layer is the smooth one (:mod:`formation_env.control.nsb_smooth`: the tasks as
  barrier constraints of one QP for the team, a command continuous in the state).
* ``avoid="leader"``: NSB shapes the formation's reference, the point every slot follows,
  with the leader's safety radius ``d = leader_safety_factor * r + leader_safety_margin``. The whole team then
  moves around the obstacle and keeps its shape (thesis Figs. 7.2 and 7.5). Pushing only the
  leader's command would not do: the Nash followers expect the leader to return to its
  reference and drive straight on.

The controller's settings are a :class:`NashNSBParams`; :data:`PRESETS` holds the thesis's
configurations under their policy-registry names, and a scenario's ``reference_policy``
names the one its figure uses.

The policy keeps a little memory between calls: which obstacle tasks were in charge, their
kept sides and, in leader mode, the shaped reference. It is advanced by the time stored
in the state: a call at a later time advances it, a call at the same time repeats the last
step (calls are idempotent), a call at an earlier time restarts that batch row.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np

from .._validate import flag, positive
from ..errors import ArgumentTypeError, InvalidArgumentError, UnstableSamplingError
from ..sim.dynamics import step as zoh_step
from ..sim.state import batch_mask
from ..threads import over_rows
from .game import FormationGame
from .nsb import NSBParams, nsb_command
from .policy import Policy, PolicyStep, RolloutPlan
from .registry import register_policy

AVOID_MODES = ("all", "leader", "none")


@dataclass(frozen=True)
class NashNSBParams:
    """Settings of :class:`NashNSBBCPolicy` (frozen, validated).

    Parameters
    ----------
    avoid : {"all", "leader", "none"}
        Who avoids obstacles (see the module docstring).
    horizon : float
        Game horizon T [s] of the receding-horizon Nash game (thesis: 10).
    safety_factor, safety_margin : float
        Safety radius ``d = safety_factor * r + safety_margin`` [m] in ``avoid="all"`` mode.
    leader_safety_factor, leader_safety_margin : float
        The same for ``avoid="leader"`` (thesis: d = 3 r in Fig. 7.2, d = r in Fig. 7.5).
    vehicle_safety_distance : float or None
        In ``avoid="all"`` mode vehicles also keep this distance [m] from each other
        (centre to centre); None: vehicles are not obstacles of the NSB layer (the thesis).
    leader_return_stiffness : float
        Leader mode (the package's resolution; the thesis does not say): once NSB releases it,
        the shaped reference returns to the nominal one as a critically damped spring,
        ``a = -k dp - 2 sqrt(k) dv``, with ``k`` this stiffness [1/s^2]. The default 0.1 is
        a natural frequency of about 0.32 rad/s: slow, so the back rows clear the obstacle too.
    broadcast_reference_acceleration : bool
        Leader mode: feed the shaped reference's acceleration forward to every vehicle
        (default), or only to the leader (the followers then get the nominal reference's).
    nsb : NSBParams
        Gains of the obstacle task.
    saturate : bool
        Clip commands component-wise to ``±scenario.u_max`` (the actuator limit and the
        action space of the environments).
    allow_unstable : bool
        Build the controller even if its loop, sampled at the scenario's dt, is unstable
        (for studying instability); otherwise that is refused with
        :class:`~formation_env.errors.UnstableSamplingError`.
    """

    avoid: str = "all"
    horizon: float = 10.0
    safety_factor: float = 1.0
    safety_margin: float = 0.6
    leader_safety_factor: float = 3.0
    leader_safety_margin: float = 0.0
    vehicle_safety_distance: float | None = 0.5
    leader_return_stiffness: float = 0.1
    broadcast_reference_acceleration: bool = True
    nsb: NSBParams = field(default_factory=NSBParams)
    saturate: bool = True
    allow_unstable: bool = False

    def __post_init__(self) -> None:
        if self.avoid not in AVOID_MODES:
            raise InvalidArgumentError(f"avoid must be one of {AVOID_MODES}, got {self.avoid!r}")
        for name in ("horizon", "safety_factor", "leader_safety_factor", "leader_return_stiffness"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        for name in ("safety_margin", "leader_safety_margin"):
            object.__setattr__(self, name, positive(name, getattr(self, name), allow_zero=True))
        if self.vehicle_safety_distance is not None:
            object.__setattr__(self, "vehicle_safety_distance",
                               positive("vehicle_safety_distance", self.vehicle_safety_distance))
        if not isinstance(self.nsb, NSBParams):
            raise ArgumentTypeError(f"nsb must be an NSBParams, got {type(self.nsb).__name__}")
        for name in ("saturate", "allow_unstable", "broadcast_reference_acceleration"):
            flag(name, getattr(self, name))

    def safety_radius(self, obs_r):
        """Safety radius ``d`` [m] of obstacles of radius ``obs_r`` in this avoidance mode.

        The one place this rule is written: the controller, the environments' frames and the
        result figures all call it. None when no vehicle avoids (``avoid="none"``).
        """
        if self.avoid == "none":
            return None
        if self.avoid == "leader":
            return self.leader_safety_factor * np.asarray(obs_r) + self.leader_safety_margin
        return self.safety_factor * np.asarray(obs_r) + self.safety_margin


#: The thesis's configurations, under their names in the policy registry.
PRESETS: dict[str, NashNSBParams] = {
    "nash-nsb-all": NashNSBParams(avoid="all"),                                   # Fig. 7.6 onwards
    "nash-nsb-leader-3r": NashNSBParams(avoid="leader", leader_safety_factor=3.0),  # Fig. 7.2
    "nash-nsb-leader-r": NashNSBParams(avoid="leader", leader_safety_factor=1.0),   # Fig. 7.5
    "nash": NashNSBParams(avoid="none"),                                          # no obstacle layer
    # the thesis's law as literally as it runs: eq. 36's velocity-level task with its
    # Lambda_o = 0.01 used as the radial acceleration, activation at the safety circle, no
    # look-ahead, no hysteresis, no side keeping, vehicles not obstacles of one another
    "nash-nsb-thesis": NashNSBParams(avoid="all", safety_margin=0.0, vehicle_safety_distance=None,
                                     nsb=NSBParams(k_p=0.01, hysteresis=0.0, min_slide=0.0, lookahead=0.0,
                                                   level="thesis", activation="switched")),
}

#: one-line descriptions of the presets (the evaluation reports show them)
PRESET_DESCRIPTIONS = {
    "nash-nsb-all": "reference: Nash + smooth NSB (barrier constraints, one team QP), every vehicle avoids",
    "nash-nsb-leader-3r": "reference: Nash + NSB, only the leader avoids, d = 3r (Fig. 7.2)",
    "nash-nsb-leader-r": "reference: Nash + NSB, only the leader avoids, d = r (Fig. 7.5)",
    "nash": "Nash formation command, no avoidance",
    "nash-nsb-thesis": "the thesis's law literally: eq. 36 at velocity level, Λ_o = 0.01, switched, no additions",
}


def scenario_params(scenario) -> NashNSBParams:
    """The preset a scenario's ``reference_policy`` names, or the default (every vehicle avoids)."""
    return PRESETS.get(scenario.reference_policy, PRESETS["nash-nsb-all"])


class NashNSBBCPolicy(Policy):
    """Receding-horizon Nash formation control with null-space-based obstacle avoidance.

    Parameters
    ----------
    scenario : Scenario
        Supplies the formation, the game weights, dt and u_max.
    avoid : {"all", "leader", "none"}, optional
        Who avoids obstacles; replaces ``params.avoid``.
    params : NashNSBParams, optional
        The controller's settings; by default the preset the scenario's ``reference_policy``
        names (:func:`scenario_params`).
    nsb, saturate : optional
        Replace ``params.nsb`` and ``params.saturate``.
    compiled : bool or None, optional
        Compute each call in the compiled kernel (:mod:`formation_env.compiled.reference`, the
        twin of this class's array code, equal to it to rounding: ``tests/test_compiled.py``):
        None (default) where the law has one (the smooth layer, or no avoidance) and numba is
        installed, True to insist (refused where it cannot), False for the array code.

    Notes
    -----
    ``policy(state)`` maps the global state (:mod:`formation_env.sim.state`) to accelerations:
    ``(state_dim,) -> (N, m)`` and ``(B, state_dim) -> (B, N, m)``.
    """

    description = "Nash + NSB (the thesis's controller)"
    batches_rows = True

    def __init__(self, scenario, avoid: str | None = None, *, params: NashNSBParams | None = None,
                 nsb: NSBParams | None = None, saturate: bool | None = None,
                 compiled: bool | None = None) -> None:
        super().__init__(scenario)
        if compiled is not None and not isinstance(compiled, bool):
            raise ArgumentTypeError(f"compiled must be True, False or None (where possible), got {compiled!r}")
        self.compiled = compiled
        self._kernel = None          # the compiled step's settings once resolved (False: the array code)
        scenario = self.scenario  # a registered ID resolved
        if params is None:
            params = scenario_params(scenario)
        elif not isinstance(params, NashNSBParams):
            raise ArgumentTypeError(f"params must be a NashNSBParams, got {type(params).__name__}")
        changes = {k: v for k, v in (("avoid", avoid), ("nsb", nsb), ("saturate", saturate)) if v is not None}
        self.params = dataclasses.replace(params, **changes) if changes else params
        self.avoid, self.nsb, self.saturate = self.params.avoid, self.params.nsb, bool(self.params.saturate)
        f = scenario.formation
        self.game = FormationGame(f, self.params.horizon, leader_weight=scenario.leader_weight,
                                  leader_terminal_weight=scenario.leader_terminal_weight,
                                  control_weight=scenario.control_weight)
        self._K2 = self._nominal_gain()                      # (N, 2N), per axis
        if not self.params.allow_unstable:
            self._check_sampling(scenario.dt)
        self._mem: dict | None = None

    #: what the nominal law is (named in errors); a subclass with another gain names its own
    law_name = "Nash"

    def _nominal_gain(self) -> np.ndarray:
        """The per-axis gain (N, 2N) of the nominal command ``u_ref - K e``: the game's Nash gain."""
        return self.game.solve().gain_axis

    def _check_sampling(self, dt: float) -> None:
        st = self.game.stability(dt, gain=self._K2)
        if not st["sampled_stable"]:
            best = self.game.largest_stable_dt(dt, gain=self._K2)
            loop = "stable" if st["continuous_stable"] else "unstable"
            raise UnstableSamplingError(
                f"the {self.law_name} formation loop sampled at dt = {dt:g} s is unstable (spectral radius "
                f"{st['spectral_radius']:.3g} >= 1; continuous loop {loop})"
                + (f"; it is stable for dt below {best:.4g} s" if best > 0 else "")
                + ". Lower dt, change the weights, or pass NashNSBParams(allow_unstable=True) to study it.")

    def rollout_plan(self):
        """The compiled loop's plan: every mode with the smooth layer (``avoid="none"`` in any m).

        None for the switched layer, for a subclass that changes the law, and for ``m != 2``
        with avoidance (the kernel's tangents are planar).
        """
        if type(self)._act is not NashNSBBCPolicy._act:
            return None
        if self.avoid != "none" and (self.nsb.activation != "smooth" or self.layout.m != 2):
            return None
        return RolloutPlan(self.avoid, self._K2, self.params)

    def safety_radius(self, obs_r):
        """``params.safety_radius``: None when no vehicle avoids (``avoid="none"``)."""
        return self.params.safety_radius(obs_r)

    @property
    def gain_axis(self) -> np.ndarray:
        """K per axis, shape (N, 2 N): the gain :attr:`gain` repeats on every axis (the Nash gain,
        or a subclass's, e.g. the cooperative one)."""
        return self._K2.copy()

    @property
    def gain(self) -> np.ndarray:
        """K, shape (N m, 2 N m): ``u = u_ref - K (z - z_d)``, z = [p_0, v_0, p_1, ...]."""
        return np.kron(self._K2, np.eye(self.layout.m))

    def reset(self) -> None:
        """Forget the memory of every batch row."""
        self._mem = None

    # ------------------------------------------------------------------ internals
    def _memory(self, t: np.ndarray) -> dict:
        """Memory for this call's rows: advanced, repeated or restarted by time (see module)."""
        B, N, K, m = t.shape[0], self.layout.n, self.layout.k, self.layout.m
        K_all = K + N if self.params.vehicle_safety_distance is not None else K  # all mode: obstacles, then vehicles

        def fresh():
            return {
                "t": np.full(B, -np.inf), "dp": np.zeros((B, m)), "dv": np.zeros((B, m)),
                "da": np.zeros((B, m)), "active_in": np.zeros((B, N, K_all), bool),
                "side_in": np.zeros((B, N, K_all)), "active_out": np.zeros((B, N, K_all), bool),
                "side_out": np.zeros((B, N, K_all)), "ref_active_in": np.zeros((B, 1, K), bool),
                "ref_side_in": np.zeros((B, 1, K)), "ref_active_out": np.zeros((B, 1, K), bool),
                "ref_side_out": np.zeros((B, 1, K)),
            }

        mem = self._mem
        if mem is None or mem["t"].shape[0] != B:
            mem = fresh()
        restart = t < mem["t"]
        advance = t > mem["t"]
        if restart.any():
            start = fresh()        # built only when some row starts over (most calls step every row on)
            new = {k: np.where(batch_mask(restart, v), start[k], v) for k, v in mem.items()}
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

    def _kernel_settings(self):
        """The compiled step's settings ``(tasks, gain, fs, ints, I, J)``, or False for the array code."""
        if self._kernel is None:
            self._kernel = self._resolve_kernel()
        return self._kernel

    def _resolve_kernel(self):
        if self.compiled is False:
            return False
        plan = self.rollout_plan()
        if plan is None:
            if self.compiled:
                raise InvalidArgumentError(
                    f"compiled=True: this controller has no compiled law (avoid={self.avoid!r}, activation="
                    f"{self.nsb.activation!r}, m = {self.layout.m}; the kernel runs the smooth layer in the "
                    "plane, or no avoidance); pass compiled=None or False")
            return False
        from ..compiled import jit
        from ..compiled.reference import policy_rows

        if not jit.wanted(self.compiled, warn=False):      # simulate warns where numba is missing
            return False
        jit.announce_compile(policy_rows)
        fs, ints = plan.settings(self.scenario)
        I, J = np.triu_indices(self.layout.n, 1)
        return (plan.task_count(self.layout.n, self.layout.k), np.ascontiguousarray(plan.gain, dtype=float), fs,
                ints, I.astype(np.int64), J.astype(np.int64))

    def _act(self, arr: np.ndarray) -> PolicyStep:
        kernel = self._kernel_settings()
        if kernel is not False:
            return self._act_compiled(arr, *kernel)
        s = self.layout.unpack(arr)
        mem = self._memory(s["t"])
        d = self.params.safety_radius(s["obs_r"])
        a_ref, e = s["a_ref"], s["e"]
        if self.avoid == "leader":
            ld = self.scenario.formation.leader
            kp = self.params.leader_return_stiffness
            kd = 2 * kp ** 0.5                                           # critically damped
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
            if self.params.broadcast_reference_acceleration:
                ff = a_r[:, None, :]                     # every vehicle follows the shaped reference
            else:                                        # only the leader gets its acceleration
                ff = np.repeat(a_ref[:, None, :], e.shape[1], axis=1)
                ff[:, ld] = a_r
        else:
            ff = a_ref[:, None, :]
        B, N, m = e.shape[0], e.shape[1], e.shape[3]
        # u_nash = a_ref - K e per axis, as a stacked product (N, 2N) @ (B, 2N, m): every row is
        # one small product of the same shape, so it comes out the same for any batch size (a
        # single (B m, 2N) @ (2N, N) product does not)
        u_nash = ff - np.matmul(self._K2, e.reshape(B, 2 * N, m))
        nsb_active = np.zeros(u_nash.shape[:2], bool)
        tasks = np.zeros((B, N, 0), bool)
        u = u_nash
        if self.avoid == "all":
            # the obstacles, then every other vehicle as an obstacle too
            u, act, side = nsb_command(s["p"], s["v"], u_nash, s["obs_p"], s["obs_v"], s["obs_present"], d,
                                       mem["active_in"], mem["side_in"], self.nsb,
                                       vehicle_distance=self.params.vehicle_safety_distance)
            mem["active_out"], mem["side_out"] = act, side
            tasks = act
            nsb_active = act.any(axis=2)
        elif self.avoid == "leader":                    # the leader's tasks are its reference's
            ld = self.scenario.formation.leader
            tasks = np.zeros((B, N, mem["ref_active_out"].shape[2]), bool)
            tasks[:, ld] = mem["ref_active_out"][:, 0]
            nsb_active = tasks.any(axis=2)
        saturated = np.zeros_like(nsb_active)
        if self.saturate:
            lim = self.scenario.u_max
            saturated = (np.abs(u) > lim).any(axis=2)
            u = np.clip(u, -lim, lim)
        self._mem = mem
        return PolicyStep(u=u, u_nominal=u_nash, safety_active=nsb_active, saturated=saturated,
                          task_active=tasks)

    def _act_compiled(self, arr, T, gain, fs, ints, I, J) -> PolicyStep:
        """``_act`` by the compiled kernel: the same law and memory, every row in one call."""
        from ..compiled.reference import policy_rows

        lay = self.layout
        B, N, m, K = arr.shape[0], lay.n, lay.m, lay.k
        mem = self._memory(arr[:, -1])
        d = self.params.safety_radius(lay.obstacle_radii(arr))
        d = np.zeros((B, K)) if d is None else np.ascontiguousarray(d, dtype=float)
        leader = self.avoid == "leader"
        side_in = np.ascontiguousarray(mem["ref_side_in"] if leader else mem["side_in"])
        u, u_nash = np.empty((B, N, m)), np.empty((B, N, m))                  # the kernel fills every output
        act, sat, tasks = np.empty((B, N), bool), np.empty((B, N), bool), np.empty((B, N, T), bool)
        side_out, da = np.empty_like(side_in), np.empty((B, m))
        c = np.ascontiguousarray
        arr, dp, dv = c(arr, dtype=float), c(mem["dp"]), c(mem["dv"])

        def rows(lo, hi):                   # each row is independent: blocks run on their own threads
            s = slice(lo, hi)
            policy_rows(arr[s], N, m, K, d[s], side_in[s], dp[s], dv[s], gain, fs, ints, I, J,
                        u[s], u_nash[s], act[s], sat[s], tasks[s], side_out[s], da[s])
        over_rows(rows, B)                  # as many threads as the call's kernel_threads
        if leader:
            mem["da"], mem["ref_side_out"] = da, side_out
            mem["ref_active_out"] = tasks[:, self.scenario.formation.leader][:, None]
        elif self.avoid == "all":
            mem["side_out"], mem["active_out"] = side_out, tasks
        self._mem = mem
        return PolicyStep(u=u, u_nominal=u_nash, safety_active=act, saturated=sat, task_active=tasks)


def _from_preset(preset: str, scenario, seed=None) -> NashNSBBCPolicy:
    """Registry factory of a preset (a module-level function: picklable with ``functools.partial``)."""
    return NashNSBBCPolicy(scenario, params=PRESETS[preset])


for _name in PRESETS:
    register_policy(_name, functools.partial(_from_preset, _name), PRESET_DESCRIPTIONS[_name])
