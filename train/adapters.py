"""The batched core as a stable-baselines3 ``VecEnv``: every copy in one array computation.

Modes
-----
``joint``
    One sub-env per copy of the scenario; the action is every vehicle's acceleration,
    flattened, in units of ``action_scale`` m/s^2 (the box is ``±u_max / action_scale``; by
    default the unit is ``u_max`` and the box ``[-1, 1]``; :mod:`train.action_units` says why
    a smaller unit learns better). Reward: the team's summed reward.
    The observation is, with ``observation="local"`` (default), every vehicle's local
    observation (:mod:`formation_env.envs.observations`) side by side, N times its length: all
    relative quantities, which normalise well; with ``observation="state"``, the global
    state (:mod:`formation_env.sim.state`) of the Gymnasium env, with absolute positions and time.
``residual``
    As ``joint``, but the action (times ``residual_scale`` m/s^2) is added to the reference
    controller's command; the sum is limited to ±u_max (the actuator bound). The observation
    ends with the reference's command of the state (every vehicle's, divided by u_max), and
    each vehicle's reward pays ``residual_cost · dt · |δ_i|²`` for its residual δ_i [m/s^2]
    on top of the game's cost (the held-out scores and ``step_rewards`` do not).
``deviate``
    One vehicle (``deviator``) deviates from the reference while the others run it: the
    action is that vehicle's correction (times ``residual_scale`` m/s^2) to its reference
    command, the sum limited to ±u_max; it observes its local observation followed by its
    reference command (divided by u_max), and is rewarded with its own reward only (its game
    cost J_i's step and any collision penalty), minus ``residual_cost · dt · |δ|²``. A policy
    that raises this return lowers the deviator's J_i against the others' reference laws: a
    lower bound on the exploitability of the reference as a Nash equilibrium of the episode
    (:mod:`formation_env.control.exploitability` gives the exact one where the game is LQ).
    With ``observation="team"`` the deviator also observes its copy's state in the team's frame
    (:func:`train.features.critic_features`): the Markov state of the game, which a best
    response may need (its local observation does not hold its neighbours' neighbours).
``shared``
    Parameter sharing: one sub-env per vehicle of every copy (B N of them), each observing
    its local observation (:mod:`formation_env.envs.observations`), acting with its own
    acceleration (in units of ``action_scale``, as ``joint``) and rewarded with its own reward, as SuperSuit's
    ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` would give, but batched.

With ``critic_state`` (``shared`` mode; MAPPO), each vehicle's observation is followed by the
global state of its copy in the team's frame and a one-hot of the vehicle's index
(:func:`train.features.critic_features`): the centralised critic's input (:mod:`train.mappo`),
which the actor does not read. Without it, ``shared`` is IPPO with
parameter sharing: actor and critic both on the local observation.

``reward="log_cost"`` trains on ``-log(1 + c / c0)`` of every vehicle's step cost
``c = -r_i >= 0`` (its game cost of the step plus any collision penalty; ``c0`` = 0.1) instead
of ``-c``: the same order of preference step by step, but a team that drifts away (costs grow
with the square of the error) no longer swamps the return's scale. The evaluation suite
always scores the game's own cost.

With ``desync_starts`` (what ``train.run`` trains with), the first episode of each copy is
truncated after a number of steps drawn uniformly from 1 to the episode length (a truncation,
so its value is bootstrapped), and the copies run staggered from then on instead of all
starting, meeting each obstacle and ending together. Held-out evaluation (``reset_seeds``)
runs whole episodes.

Episodes end for the whole team; SB3's convention follows: a finished copy is reset in the
same step, its last observation in ``infos[i]["terminal_observation"]`` and
``infos[i]["TimeLimit.truncated"]`` set on truncation. Copy r's first episode is seeded
``seed + r``; later episodes continue that copy's generator, or, with ``reset_seeds``, every
``reset()`` starts the same episodes again (held-out evaluation seeds).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from formation_env import Episodes, InvalidArgumentError
from formation_env._validate import integer, positive
from formation_env.envs.options import make_options

from .features import critic_dim, critic_features, reference_features
from .objective import REWARDS, training_reward

MODES = ("joint", "residual", "shared", "deviate")
#: the modes whose action is a correction to the reference controller's command
RESIDUAL_MODES = ("residual", "deviate")
OBSERVATIONS = ("local", "state", "team")


class FormationSB3VecEnv(VecEnv):
    """B copies of a scenario as an SB3 ``VecEnv`` (see the module docstring).

    Parameters
    ----------
    scenario : str or Scenario
    num_envs : int
        B, the number of copies (``shared`` mode has B N sub-envs).
    mode : {"joint", "residual", "shared", "deviate"}
    residual_scale : float
        m/s^2 per unit of residual action (``residual`` and ``deviate`` modes).
    deviator : int, optional
        ``deviate`` mode: the index of the vehicle that learns (required there, refused elsewhere).
    action_scale : float, optional
        Joint and shared modes: m/s^2 per unit of action (default ``u_max``: the box is
        ``[-1, 1]``); the box is ``±u_max / action_scale``.
    critic_state : bool
        Shared mode: append the global state and the vehicle's one-hot index to every
        observation, for a centralised critic (see the module docstring).
    seed : int
        Copy r's first episode is seeded ``seed + r``.
    observation : {"local", "state"}
        What a joint or residual policy observes (``shared``: always local); ``deviate`` mode:
        ``"local"`` or ``"team"`` (see the module docstring).
    reward : {"cost", "log_cost"}
        The training reward (see the module docstring).
    reset_seeds : list of int, optional
        Seeds every ``reset()`` uses for the copies (one per copy).
    desync_starts : bool
        Truncate each copy's first episode at a random length (see the module docstring);
        not with ``reset_seeds``.
    residual_cost : float
        Residual and deviate modes: the weight of the residual's size in the training reward.
    **options
        :class:`~formation_env.EnvOptions` (``collision_penalty``, ...).
    """

    def __init__(self, scenario, num_envs: int = 8, *, mode: str = "joint", residual_scale: float = 2.0,
                 seed: int = 0, reset_seeds=None, observation: str = "local", reward: str = "cost",
                 desync_starts: bool = False, residual_cost: float = 0.0, action_scale: float | None = None,
                 critic_state: bool = False, deviator: int | None = None, **options) -> None:
        if mode not in MODES:
            raise InvalidArgumentError(f"mode must be one of {MODES}, got {mode!r}")
        allowed = {"shared": ("local",), "deviate": ("local", "team")}.get(mode, ("local", "state"))
        if observation not in allowed:
            raise InvalidArgumentError(f"observation must be one of {allowed} in mode {mode!r}, got {observation!r}")
        self.observation = observation
        if critic_state and mode != "shared":
            raise InvalidArgumentError(f"critic_state (a centralised critic per vehicle) needs mode 'shared', "
                                       f"got mode {mode!r}")
        self.critic_state = bool(critic_state)
        if reward not in REWARDS:
            raise InvalidArgumentError(f"reward must be one of {REWARDS}, got {reward!r}")
        self.reward = reward
        if reset_seeds is not None and len(reset_seeds) != num_envs:
            raise InvalidArgumentError(f"reset_seeds must hold {num_envs} seeds, one per copy; got {len(reset_seeds)}")
        if not residual_scale > 0:
            raise InvalidArgumentError(f"residual_scale must be > 0, got {residual_scale!r}")
        residual = mode in RESIDUAL_MODES
        if action_scale is not None:
            if residual:
                raise InvalidArgumentError("action_scale is the unit of joint and shared actions; a residual's "
                                           "unit is residual_scale")
            positive("action_scale", action_scale)
        options.setdefault("reference_info", residual)
        self.mode, self.residual = mode, residual
        self._ep = Episodes(scenario, num_envs, make_options(options), need_reference=residual)
        self.scenario = self._ep.scenario
        self.B, self.N, self.m = num_envs, self._ep.core.N, self._ep.core.m
        if (deviator is None) == (mode == "deviate"):
            raise InvalidArgumentError(f"deviator (the index of the vehicle that learns) is deviate mode's, and it "
                                       f"needs one; got deviator {deviator!r} in mode {mode!r}")
        if deviator is not None:
            integer("deviator", deviator, low=0, high=self.N - 1)
        self.deviator = deviator
        if residual:
            self.scale = float(residual_scale)
        else:
            self.scale = self.scenario.u_max if action_scale is None else float(action_scale)
        #: the action box's bound, in action units (1 in residual mode: ±residual_scale m/s^2)
        self.action_bound = 1.0 if residual else self.scenario.u_max / self.scale
        self.render_mode = None
        self.seed_base, self.reset_seeds = int(seed), reset_seeds
        if mode == "shared":
            obs_dim, act_dim, n = self._ep.obs_layout.dim, self.m, self.B * self.N
            #: where the actor's part of an observation ends (the critic's part follows, if any)
            self.local_dim = obs_dim
            obs_dim += critic_dim(self._ep.core.layout) if critic_state else 0
        elif mode == "deviate":   # its own observation and its own reference command (and the team's state)
            obs_dim, act_dim, n = self._ep.obs_layout.dim + self.m, self.m, self.B
            obs_dim += critic_dim(self._ep.core.layout) if observation == "team" else 0
        else:
            obs_dim = self._ep.core.layout.dim if observation == "state" else self.N * self._ep.obs_layout.dim
            obs_dim += self.N * self.m if mode == "residual" else 0          # the reference's command
            act_dim, n = self.N * self.m, self.B
        super().__init__(n, spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32),
                         spaces.Box(-self.action_bound, self.action_bound, (act_dim,), np.float32))
        self._actions: np.ndarray | None = None
        self._started = False
        if desync_starts and reset_seeds is not None:
            raise InvalidArgumentError("desync_starts staggers training copies; held-out episodes (reset_seeds) run "
                                       "whole")
        self.desync_starts = bool(desync_starts)
        if not residual_cost >= 0:
            raise InvalidArgumentError(f"residual_cost must be >= 0, got {residual_cost!r}")
        self.residual_cost = float(residual_cost)
        self._first = np.zeros(self.B, bool)            # rows still in their shortened first episode
        self._cut = np.full(self.B, self._ep.core.max_episode_steps)

    # ------------------------------------------------------------------ VecEnv API
    def reset(self):
        seeds = self._row_seeds()
        self._ep.reset(seeds=seeds)
        self._started = True
        self._reset_seeds()
        if self.desync_starts:           # a stream of its own: the episodes' generators are untouched
            rng = np.random.default_rng([self.seed_base, 0xDE5C])
            self._cut = rng.integers(1, self._ep.core.max_episode_steps + 1, size=self.B)
            self._first[:] = True
        return self._observe()

    def step_async(self, actions) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        if self.mode == "deviate":      # the others' corrections are zero: they run the reference
            a = np.zeros((self.B, self.N, self.m))
            a[:, self.deviator] = self._actions.reshape(self.B, self.m).astype(np.float64) * self.scale
        else:
            a = self._actions.reshape(self.B, self.N, self.m).astype(np.float64) * self.scale
        self._actions = None
        rewards, terminated, truncated = self._ep.step(a, residual=self.residual)
        if self._first.any():
            truncated = truncated | (self._first & (self._ep.core.steps >= self._cut) & ~terminated)
        #: the core's infos and rewards of this step, (B, N, ...), before finished copies are reset
        self.step_infos, self.step_rewards = self._ep.infos, rewards
        if self.residual and self.residual_cost:
            rewards = rewards - self.residual_cost * self.scenario.dt * np.sum(a * a, axis=-1)
        rewards = training_reward(rewards, self.reward)
        obs = self._observe()
        done = terminated | truncated
        n_per = self.N if self.mode == "shared" else 1
        infos = [{} for _ in range(self.num_envs)]
        rows = np.flatnonzero(done)
        if rows.size:
            for r in rows:
                for k in range(r * n_per, (r + 1) * n_per):
                    infos[k]["terminal_observation"] = obs[k].copy()
                    infos[k]["TimeLimit.truncated"] = bool(truncated[r] and not terminated[r])
            self._ep.reset(rows)                  # SB3: reset in the same step
            self._first[rows] = False
            fresh = self._observe()
            idx = np.concatenate([np.arange(r * n_per, (r + 1) * n_per) for r in rows])
            obs[idx] = fresh[idx]
        if self.mode == "shared":
            rew, dones = rewards.reshape(-1), np.repeat(done, self.N)
        elif self.mode == "deviate":
            rew, dones = rewards[:, self.deviator], done
        else:
            rew, dones = rewards.sum(axis=1), done
        return obs, rew.astype(np.float32), dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name, value, indices=None) -> None:
        # one object holds every sub-env: an attribute can only be set for all of them at once
        chosen = sorted(set(self._get_indices(indices)))
        if chosen != list(range(self.num_envs)):
            raise InvalidArgumentError(f"set_attr({attr_name!r}) sets the attribute of every sub-env at once (they "
                                       f"are one batched object); indices {indices!r} name only some of them")
        setattr(self, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        return [getattr(self, method_name)(*method_args, **method_kwargs)
                for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(list(self._get_indices(indices)))

    def get_images(self):
        return [None] * self.num_envs

    def get_state(self) -> dict:
        """Where every copy is (the batched core, its random generators, the reference's memory):
        what a checkpoint keeps so that a resume continues the same episodes (:mod:`train.resume_state`)."""
        return {"episodes": self._ep, "started": self._started, "seeds": list(self._seeds),
                "first": self._first.copy(), "cut": self._cut.copy()}

    def set_state(self, state: dict) -> None:
        """Continue from a :meth:`get_state` of an env made with the same arguments."""
        self._ep, self._started, self._seeds = state["episodes"], state["started"], list(state["seeds"])
        if "first" in state:              # checkpoints before desync_starts: all copies in step
            self._first, self._cut = state["first"].copy(), state["cut"].copy()
        self.scenario = self._ep.scenario

    # ------------------------------------------------------------------ helpers
    @property
    def reference(self):
        """The reference controller (a :class:`formation_env.Policy`) the env runs, or None."""
        return self._ep.reference

    @property
    def reference_avoid(self) -> str | None:
        """Avoidance mode of the reference controller the env runs (None if it runs none or it has no mode)."""
        return getattr(self._ep.reference, "avoid", None)

    def states(self) -> np.ndarray:
        """The global state of every copy, (B, state_dim) float64 (:mod:`formation_env.sim.state`)."""
        return self._ep.state()

    def local_observations(self) -> np.ndarray:
        """Every vehicle's local observation, (B, N, obs_dim) float32 (:mod:`formation_env.envs.observations`)."""
        return self._ep.local_observations()

    def reference_actions(self) -> np.ndarray:
        """The reference controller's action for the current observations, in action units
        (m/s^2 / ``scale``, as the policy outputs them), shaped like a batch of actions.
        Needs ``reference_info=True``; zeros in residual and deviate modes (the reference's own residual)."""
        if self.residual:
            return np.zeros((self.num_envs,) + self.action_space.shape, np.float32)
        ref = self._ep.infos.get("reference_action")
        if ref is None:
            raise InvalidArgumentError("create the env with reference_info=True to read the reference actions")
        return (ref / self.scale).reshape(self.num_envs, -1).astype(np.float32)

    def _row_seeds(self) -> list:
        if self.reset_seeds is not None:
            return list(self.reset_seeds)
        if any(s is not None for s in self._seeds):  # model.set_random_seed() -> env.seed()
            per = self.N if self.mode == "shared" else 1
            return [self._seeds[r * per] for r in range(self.B)]
        if not self._started:
            return [self.seed_base + r for r in range(self.B)]
        return [None] * self.B

    def _observe(self) -> np.ndarray:
        if self.mode == "deviate":
            i, u_ref = self.deviator, self._ep.infos["reference_action"]
            parts = [self._ep.local_observations()[:, i], reference_features(u_ref[:, i:i + 1], self.scenario.u_max)]
            if self.observation == "team":
                team = critic_features(self._ep.state(), self._ep.core.layout, self.scenario.formation.leader)
                parts.append(team[i::self.N])
            return np.concatenate(parts, axis=1)
        if self.observation == "state":
            obs = self._ep.state().astype(np.float32)
        else:
            obs = self._ep.local_observations().reshape(self.num_envs, -1)
        if self.mode == "residual":
            return np.concatenate([obs, reference_features(self._ep.infos["reference_action"], self.scenario.u_max)],
                                  axis=1)
        if self.critic_state:
            return np.concatenate([obs, critic_features(self._ep.state(), self._ep.core.layout,
                                                        self.scenario.formation.leader)], axis=1)
        return obs

