"""The PettingZoo ``ParallelEnv`` of every scenario: one agent per vehicle.

>>> env = formation_env.parallel_env("Formation-MovingObstacle-v0")
>>> obs, infos = env.reset(seed=0)
>>> actions = {a: env.action_space(a).sample() for a in env.agents}
>>> obs, rewards, terminations, truncations, infos = env.step(actions)

Agents ``vehicle_0 ... vehicle_{N-1}``; ``vehicle_0`` is the leader (the formation's
leader index). Spaces, reward and episode end: see ``docs/envs/`` and
:mod:`formation_env.envs.episode`, :mod:`formation_env.envs.observations`.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ..errors import ArgumentTypeError, InvalidArgumentError, ShapeError
from .episode import INFO_KEYS, Episodes
from .options import check_reset_options, make_options
from .rendering import RENDER_MODES, LazyRenderer


class FormationParallelEnv(ParallelEnv):
    """Multi-agent formation keeping among obstacles (see :func:`parallel_env`)."""

    metadata = {"name": "formation_env_v0", "render_modes": list(RENDER_MODES), "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, scenario, *, render_mode: str | None = None, **options) -> None:
        self.options = make_options(options, also=("render_mode",))
        self._ep = Episodes(scenario, 1, self.options)
        sc = self.scenario = self._ep.scenario
        f = sc.formation
        self.metadata = dict(self.metadata, render_fps=round(1.0 / sc.dt))
        self._renderer = LazyRenderer(self._ep, render_mode, self.metadata["render_fps"])  # checks the mode
        self.render_mode = render_mode
        order = [f.leader] + [i for i in range(f.n_vehicles) if i != f.leader]
        self._index = {f"vehicle_{i}": i for i in order}
        self.possible_agents = [f"vehicle_{i}" for i in order]
        self._by_index = [f"vehicle_{i}" for i in range(f.n_vehicles)]
        self._agent_set = frozenset(self._by_index)
        self.agents: list[str] = []
        dim = self._ep.obs_layout.dim
        self._obs_space = spaces.Box(-np.inf, np.inf, (dim,), np.float32)
        self._act_space = spaces.Box(-sc.u_max, sc.u_max, (f.dim,), np.float32)
        self.observation_spaces = {a: self._obs_space for a in self.possible_agents}
        self.action_spaces = {a: self._act_space for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, (self._ep.core.layout.dim,), np.float64)

    @property
    def observation_names(self) -> list[str]:
        """A name for every entry of a local observation (see :mod:`formation_env.envs.observations`)."""
        return self._ep.obs_layout.names()

    @property
    def state_names(self) -> list[str]:
        """A name for every entry of :meth:`state` (see :mod:`formation_env.sim.state`)."""
        return self._ep.core.layout.names()

    def observation_space(self, agent: str) -> spaces.Box:
        # one shared object per space: PettingZoo's tests need the same object every call
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None):
        check_reset_options(options, warn=True)
        self._ep.reset(seeds=[seed])
        self.agents = list(self.possible_agents)
        return self._observations(), self._infos()

    def step(self, actions: dict):
        if not self.agents:
            raise InvalidArgumentError("the episode is over (no live agents); call reset() first")
        if not isinstance(actions, dict):
            raise ArgumentTypeError(f"actions must be a dict from agent name to action, got {type(actions).__name__}")
        if actions.keys() != self._agent_set:
            unknown = sorted(set(actions) - set(self.agents))
            missing = sorted(set(self.agents) - set(actions))
            raise InvalidArgumentError(f"actions must name every live agent once: missing {missing}, "
                                       f"unknown {unknown}")
        m = self.scenario.formation.dim
        try:  # one call for the usual case (the core converts to float64); the loop below names a bad action
            u = np.array([actions[a] for a in self._by_index])
        except (ValueError, TypeError):
            u = None
        if u is None or u.shape != (len(self._by_index), m):
            for agent, act in actions.items():
                try:
                    shape = np.shape(act)
                except ValueError:  # ragged lists
                    raise ShapeError(f"action of {agent} must have shape ({m},), got a ragged list") from None
                if shape != (m,):
                    raise ShapeError(f"action of {agent} must have shape ({m},), got {shape}")
            raise ArgumentTypeError("actions must be arrays of real numbers")
        rewards, terminated, truncated = self._ep.step(u[None])
        obs, infos = self._observations(), self._infos()
        r = rewards[0].tolist()
        # every agent is live until the team stops; zips without strict= (lengths agree by
        # construction, and the keyword costs a measurable share of these small dicts)
        rew = dict(zip(self._by_index, r))  # noqa: B905
        term = dict.fromkeys(self.agents, bool(terminated[0]))
        trunc = dict.fromkeys(self.agents, bool(truncated[0]))
        if terminated[0] or truncated[0]:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rew, term, trunc, infos

    def state(self) -> np.ndarray:
        """The global state (float64), from which :class:`NashNSBBCPolicy` acts."""
        return self._ep.state()[0]

    def render(self):
        return self._renderer.frame()

    def close(self) -> None:
        if getattr(self, "_renderer", None) is not None:  # a constructor that refused its input made none
            self._renderer.close()

    # ------------------------------------------------------------------ helpers
    # agents are all live or none (the episode ends for the team), so both follow vehicle order
    def _observations(self) -> dict:
        return dict(zip(self._by_index, self._ep.local_observations()[0]))  # noqa: B905

    def _infos(self) -> dict:
        # plain Python values (float, bool, list for vectors): one tolist() per key, then one dict
        # literal per agent (half the time of dict(zip(keys, values)) over transposed columns)
        cols = {k: arr[0].tolist() for k, arr in self._ep.infos.items()}
        cf, ct, cc = cols["cost_formation"], cols["cost_tracking"], cols["cost_control"]
        oc, vc, ok, vk = cols["obstacle_clearance"], cols["vehicle_clearance"], cols["obstacle_contact"], \
            cols["vehicle_contact"]
        se, aa = cols["slot_error"], cols["applied_action"]
        out = {a: {"cost_formation": cf[i], "cost_tracking": ct[i], "cost_control": cc[i],
                   "obstacle_clearance": oc[i], "vehicle_clearance": vc[i], "obstacle_contact": ok[i],
                   "vehicle_contact": vk[i], "slot_error": se[i], "applied_action": aa[i]}
               for i, a in enumerate(self._by_index)}
        if len(cols) > len(INFO_KEYS):  # the reference's action and NSB flags
            for k in [k for k in cols if k not in INFO_KEYS]:
                for i, a in enumerate(self._by_index):
                    out[a][k] = cols[k][i]
        return out


def parallel_env(scenario, **kwargs) -> FormationParallelEnv:
    """The PettingZoo parallel environment of a scenario.

    Parameters
    ----------
    scenario : str or Scenario
        A registered ID (``formation_env.list_scenarios()``) or a Scenario.
    render_mode : {"human", "rgb_array"} or None
    **kwargs
        The options of :class:`~formation_env.envs.options.EnvOptions`; anything else is refused.
    """
    return FormationParallelEnv(scenario, **kwargs)


def env(scenario, **kwargs):
    """The PettingZoo AEC environment of a scenario: :func:`parallel_env` through PettingZoo's
    ``parallel_to_aec`` converter (agents act in turn; the step happens when the last has acted).

    Parameters are those of :func:`parallel_env`.
    """
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(scenario, **kwargs))

