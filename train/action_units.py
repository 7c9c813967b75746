"""What one unit of a learner's action is, in m/s^2.

Release 0.1 stretched a policy's ``[-1, 1]`` onto the actuator bound ``±u_max`` (10 m/s^2),
while the 99th percentile of the reference's command components is 0.89 m/s^2 on
``Formation-RandomObstacles-v0`` (2.3 for release 0.1's switched layer) and 0.12 on
``Formation-Free-v0``. A fresh Gaussian policy (PPO's ``log_std_init=-2``: σ = 0.135 units)
then explores with 1.35 m/s^2, more than the reference's 90th percentile, and a constant bias
of 0.03 units costs thousands in Σ J_i: the optimiser works in the wrong units. On Free, the
same PPO run ends 4 orders of magnitude worse in release 0.1's unit than in the reference's
(``docs/rl/free_sanity.md``).

A config's ``action_scale`` sets the unit instead:

``"reference"`` (the default)
    The :data:`QUANTILE` of the reference controller's command components ``|u_ik|`` over
    the objective check's episodes (the training distribution: the scenario unperturbed,
    seeded like the first training copies, :mod:`train.objective`): one unit is a large
    command of the controller the learner is compared with.
``"effort"``
    The effort-weighted median of the same ``|u_ik|``: half of the reference's control effort
    (``Σ u_ik^2``) comes from components larger than one unit. Where the reference's cost lies in
    a few large commands among many tiny ones (on ``Formation-Free-v0`` the first second's
    corrections of up to 1.3 m/s^2, then commands of 0.01), this is the scale of those few:
    0.54 m/s^2 there against the 99th percentile's 0.12; on ``Formation-RandomObstacles-v0``
    0.71 against 0.89.
``"u_max"``
    Release 0.1's unit: ``±1`` is the actuator bound.
a number
    That many m/s^2 per unit.

The action box is ``±u_max / scale``, so every command the actuators can give stays
reachable (PPO clips its Gaussian samples to the box, as SB3 does); only the unit changes.
Residual mode keeps its own unit, ``residual_scale``.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.wrappers import BaseParallelWrapper

import formation_env as fe
from formation_env._validate import positive

from .objective import CHECK_EPISODES

#: which quantile of the reference's |u| components is one action unit
QUANTILE = 0.99
#: the named choices of ``action_scale``
NAMED = ("reference", "effort", "u_max")


@functools.lru_cache(maxsize=32)
def _reference_commands(scenario: str, seed: int, episodes: int) -> np.ndarray:
    """Every ``|u_ik|`` of the scenario's reference over episodes seeded ``seed, seed + 1, ...``, sorted."""
    sc = fe.get_scenario(scenario)
    results = fe.simulate_batch(sc, fe.make_policy(sc.reference_policy, sc), list(range(seed, seed + episodes)))
    return np.sort(np.abs(np.concatenate([r.u.reshape(-1) for r in results])))


def reference_scale(scenario: str, seed: int = 0, episodes: int = CHECK_EPISODES, weighting: str = "count") -> float:
    """:data:`QUANTILE` of the reference's ``|u_ik|`` (``weighting="count"``), or their effort-weighted
    median (``"effort"``: the size above which half of ``Σ u_ik^2`` lies)."""
    u = _reference_commands(fe.get_scenario(scenario).id, int(seed), int(episodes))
    if weighting == "count":
        q, name, what = float(np.quantile(u, QUANTILE)), "reference", f"at the {QUANTILE} quantile"
    elif weighting == "effort":
        effort = np.cumsum(u * u)
        q = float(u[np.searchsorted(effort, 0.5 * effort[-1])]) if effort[-1] > 0 else 0.0
        name, what = "effort", "everywhere"
    else:
        raise fe.InvalidArgumentError(f"weighting must be 'count' or 'effort', got {weighting!r}")
    if not q > 0:
        raise fe.InvalidArgumentError(f"action_scale={name!r}: the reference's commands on {scenario} are 0 {what}; "
                                      f"give action_scale in m/s^2 or 'u_max'")
    return q


def check_action_scale(value) -> None:
    """Refuse an ``action_scale`` that is neither one of :data:`NAMED` nor a positive number."""
    if isinstance(value, str):
        if value not in NAMED:
            raise fe.InvalidArgumentError(f"action_scale must be one of {list(NAMED)} or a number of m/s^2 > 0, "
                                          f"got {value!r}")
        return
    positive("action_scale", value)


def resolve(action_scale, scenario: str, seed: int = 0, episodes: int = CHECK_EPISODES) -> float:
    """The unit in m/s^2 that ``action_scale`` names for a scenario and training seed."""
    check_action_scale(action_scale)
    if action_scale in ("reference", "effort"):
        return reference_scale(fe.get_scenario(scenario).id, int(seed), int(episodes),
                               "count" if action_scale == "reference" else "effort")
    if action_scale == "u_max":
        return float(fe.get_scenario(scenario).u_max)
    return float(action_scale)


class ScaledActions(BaseParallelWrapper):
    """A PettingZoo parallel env whose actions are in units of ``scale`` m/s^2.

    Every agent's action space is the box ``±u_max / scale`` (one object, as PettingZoo's API
    asks); :meth:`step` sends ``scale`` times each action to the env, which refuses what lies
    beyond ``±u_max`` (up to its rounding slack) as it would unscaled.
    """

    def __init__(self, env, scale: float) -> None:
        super().__init__(env)
        positive("scale", scale)
        self.scale = float(scale)
        lim = env.unwrapped.scenario.u_max
        first = env.action_space(env.possible_agents[0])
        self._box = spaces.Box(-lim / self.scale, lim / self.scale, first.shape, np.float32)

    def action_space(self, agent):
        self.env.action_space(agent)                      # an unknown agent fails as in the env
        return self._box

    def step(self, actions):
        if not isinstance(actions, dict):
            return self.env.step(actions)                 # the env's own error
        return self.env.step({a: self.scale * np.asarray(u, dtype=float) for a, u in actions.items()})
