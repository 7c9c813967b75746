"""The options every environment front end takes, and the reference controller they name."""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

from .._validate import flag, integer, positive
from ..control.nash_nsb import AVOID_MODES, NashNSBBCPolicy
from ..control.policy import Policy
from ..control.registry import make_policy
from ..errors import ArgumentTypeError, InvalidArgumentError, reject_unknown


@dataclass(frozen=True)
class EnvOptions:
    """Options shared by the PettingZoo, Gymnasium and vector environments.

    Parameters
    ----------
    terminate_on_collision : bool
        End the episode (terminated) when a vehicle touches an obstacle or another vehicle.
    collision_penalty : float
        Subtracted from a vehicle's reward for every step it ends in contact.
    k_obstacles : int
        Obstacle slots in each local observation.
    sensing_range : float
        Largest surface distance [m] at which a vehicle sees an obstacle.
    k_vehicles : int
        Nearest other vehicles in each local observation (relative position and velocity,
        within ``sensing_range`` of the centre); 0 (default) for none.
    agent_id : bool
        Append a one-hot of the vehicle's index to each local observation.
    reference_info : bool or None
        Put the reference controller's action in the infos. It costs one controller call per
        step (at B = 4,096 with random actions it made the vector env 23 times slower here, the
        median of five runs; README, Performance), so ``None`` (default) turns it on only when a
        reference is named
        (``reference`` or ``reference_avoid``); residual mode runs the reference, and fills the
        infos, either way.
    reference : Policy, str or None
        The reference controller of the infos and of residual mode: a :class:`Policy` built
        for the scenario (the environment then owns its memory: give each environment its
        own), a policy spec of the registry (``"nash-cbf"``), or None for the scenario's
        ``reference_policy``.
    reference_avoid : {"all", "leader", "none"} or None
        Shorthand for ``reference=NashNSBBCPolicy(scenario, avoid=...)``; not with ``reference``.
    blas_threads : int or None
        BLAS threads a step of a batch of 64 rows or more may use; ``None`` (default) leaves
        BLAS as it is (:mod:`formation_env.threads`).
    kernel_threads : int or None
        Threads a step of a batch of 512 rows or more splits its compiled kernels across (the
        reference's of the infos too, unless it has its own); ``None`` (default): every CPU this
        process may use; 1: the caller's thread only (:mod:`formation_env.threads`).
    max_episode_steps : int or None
        Truncation length; the scenario's by default.
    """

    terminate_on_collision: bool = False
    collision_penalty: float = 1.0
    k_obstacles: int = 3
    sensing_range: float = 5.0
    k_vehicles: int = 0
    agent_id: bool = False
    reference_info: bool | None = None
    reference: Policy | str | None = None
    reference_avoid: str | None = None
    max_episode_steps: int | None = None
    blas_threads: int | None = None
    kernel_threads: int | None = None

    @property
    def wants_reference_info(self) -> bool:
        """``reference_info``, or with ``None`` whether a reference was named."""
        if self.reference_info is not None:
            return self.reference_info
        return self.reference is not None or self.reference_avoid is not None

    def __post_init__(self) -> None:
        for name in ("terminate_on_collision", "agent_id"):
            flag(name, getattr(self, name))
        if self.reference_info is not None:
            flag("reference_info", self.reference_info)
        for name in ("blas_threads", "kernel_threads"):
            if getattr(self, name) is not None:
                integer(name, getattr(self, name), low=1)
        positive("collision_penalty", self.collision_penalty, allow_zero=True)
        if self.reference_avoid is not None and self.reference_avoid not in AVOID_MODES:
            raise InvalidArgumentError(f"reference_avoid must be one of {AVOID_MODES} or None, "
                                       f"got {self.reference_avoid!r}")
        if self.reference is not None and not isinstance(self.reference, (Policy, str)):
            raise ArgumentTypeError(f"reference must be a formation_env.Policy, a policy spec (str) or None, "
                            f"got {type(self.reference).__name__}")
        if self.reference is not None and self.reference_avoid is not None:
            raise InvalidArgumentError("give reference or reference_avoid, not both")


def make_options(options: dict, also: tuple[str, ...] = ()) -> EnvOptions:
    """:class:`EnvOptions` from keyword arguments; unknown ones are refused by name.

    ``also``: the front end's own keywords (``action_mode``, ``render_mode``), named in the
    refusal among what is accepted.
    """
    reject_unknown("environment option", options, [f.name for f in dataclasses.fields(EnvOptions)] + list(also))
    return EnvOptions(**options)


def build_reference(scenario, options: EnvOptions) -> Policy:
    """The reference controller ``options`` name for ``scenario`` (see :class:`EnvOptions`)."""
    ref = options.reference
    if isinstance(ref, Policy):
        ref.check_scenario(scenario, "this environment")
        return ref
    if isinstance(ref, str):
        return make_policy(ref, scenario)
    if options.reference_avoid is not None:
        return NashNSBBCPolicy(scenario, avoid=options.reference_avoid)
    return make_policy(scenario.reference_policy, scenario)


def check_reset_options(options, *, warn: bool = False) -> None:
    """``reset(options=...)``: no option is defined, so anything but None or {} is refused.

    With ``warn`` (the PettingZoo env, whose own API test resets with ``{"options": 1}`` and
    requires it to be accepted) unknown keys give a warning instead of an error.
    """
    if options is None:
        return
    if not isinstance(options, dict):
        raise ArgumentTypeError(f"reset options must be a dict or None, got {type(options).__name__}")
    if options:
        msg = (f"reset() takes no options, got {sorted(options)}; set environment options when the "
               "environment is made (formation_env.EnvOptions)")
        if not warn:
            raise InvalidArgumentError(msg)
        warnings.warn(msg + "; they are ignored", UserWarning, stacklevel=3)
