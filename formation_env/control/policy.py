"""The policy interface every controller implements: the reference, baselines, trained models.

A policy is built for one scenario and maps the global state (:mod:`formation_env.sim.state`)
to accelerations: ``policy(state)`` takes ``(state_dim,)`` to ``(N, m)`` and
``(B, state_dim)`` to ``(B, N, m)``; ``policy.act(state)`` returns every signal of the call
as a batched :class:`PolicyStep`; ``policy.reset()`` forgets any memory. A subclass writes
``_act(states (B, state_dim)) -> PolicyStep`` only; the states it gets are validated.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

from .._validate import finite_array, integer
from ..errors import ArgumentTypeError, PolicyMismatchError, ShapeError
from ..scenarios.registry import resolve_scenario
from ..sim.scenario import Scenario
from ..sim.state import StateLayout
from ..threads import DEFAULT_BLAS_THREADS, DEFAULT_KERNEL_THREADS, batch_threads


class OldSignalNames:
    """The release-0.1 names of :attr:`u_nominal` and :attr:`safety_active`, read-only."""

    @property
    def u_nash(self) -> np.ndarray:
        """Old name of ``u_nominal``."""
        return self.u_nominal

    @property
    def nsb_active(self) -> np.ndarray:
        """Old name of ``safety_active``."""
        return self.safety_active


@dataclass(frozen=True)
class PolicyStep(OldSignalNames):
    """Everything one call of a policy computes, batched (B, ...).

    Attributes
    ----------
    u : (B, N, m)
        The command [m/s^2], as applied (after any safety layer and saturation).
    u_nominal : (B, N, m)
        The nominal command before any safety layer (the Nash command for the reference,
        the formation part for consensus + APF; the command itself for policies without
        a safety layer).
    safety_active : (B, N) bool
        Whether a safety layer changed the vehicle's command this call (the NSB obstacle
        task in charge, the CBF filter moving it, a potential field pushing it).
    saturated : (B, N) bool
        Whether the vehicle's command hit ±u_max.
    task_active : (B, N, T) bool or None
        For a layer made of tasks (the reference's NSB: one per obstacle, then one per other
        vehicle), which of vehicle i's tasks are in charge; ``safety_active`` is their
        ``any``. ``None`` for a policy without tasks: its ``safety_active`` is then one task
        per vehicle. The ``reactivations`` metric counts per task.
    """

    u: np.ndarray
    u_nominal: np.ndarray
    safety_active: np.ndarray
    saturated: np.ndarray
    task_active: np.ndarray | None = None

#: the laws of the compiled kernels (:mod:`formation_env.compiled.reference`), by their codes there
MODES = {"zero": 0, "none": 1, "all": 2, "leader": 3}


@dataclass(frozen=True)
class RolloutPlan:
    """What the compiled episode loop needs of a policy (:meth:`Policy.rollout_plan`).

    Attributes
    ----------
    mode : {"zero", "none", "all", "leader"}
        ``"zero"``: no command; ``"none"``: the Nash command alone; ``"all"``: every vehicle
        through the smooth NSB layer; ``"leader"``: NSB shapes the formation's reference.
    gain : ndarray (N, 2N)
        The Nash gain per axis, ``u = ff - gain @ e`` with e the errors ``[p_0, v_0, p_1, ...]``.
    params : NashNSBParams or None
        The reference's settings (None for ``"zero"``).
    """

    mode: str
    gain: np.ndarray
    params: object = None

    def task_count(self, n: int, k: int) -> int:
        """Tasks per vehicle the law reports for ``n`` vehicles and ``k`` obstacle slots (the zero
        floor has none and is recorded as one task per vehicle, as :func:`~formation_env.simulate` does)."""
        if self.mode == "zero":
            return 1
        if self.mode == "all":
            return k + (n if self.params.vehicle_safety_distance is not None else 0)
        return k if self.mode == "leader" else 0

    def settings(self, scenario) -> tuple[np.ndarray, np.ndarray]:
        """The kernels' settings: ``fs`` (11,) float and ``ints`` (8,) int64, in this order.

        ``fs``: leader return stiffness, u_max, k_p, k_d, min_slide, obstacle weight, vehicle
        weight, cluster gap, vehicle safety distance (-1: none), control weight, the smooth
        layer's ``ENCLOSING_PULL``. ``ints``: the mode's code (:data:`MODES`), the leader,
        broadcast the reference's acceleration, saturate, the thesis's level, enclose clusters,
        team sides, the smooth layer's ``NEWTON_STEPS``.
        """
        from .nsb_smooth import ENCLOSING_PULL, NEWTON_STEPS

        leader = scenario.formation.leader
        pr = self.params
        if pr is None:                                   # the zero floor: nothing but the costs' weight
            fs = np.zeros(11)
            fs[9] = scenario.control_weight
            return fs, np.array([MODES[self.mode], leader, 0, 0, 0, 0, 0, 0], dtype=np.int64)
        n = pr.nsb
        vd = -1.0 if pr.vehicle_safety_distance is None else float(pr.vehicle_safety_distance)
        fs = np.array([pr.leader_return_stiffness, scenario.u_max, n.k_p, n.k_d, n.min_slide, n.obstacle_weight,
                       n.vehicle_weight, n.cluster_gap, vd, scenario.control_weight, ENCLOSING_PULL])
        ints = np.array([MODES[self.mode], leader, pr.broadcast_reference_acceleration, pr.saturate,
                         n.level == "thesis", n.enclose_clusters, n.team_sides, NEWTON_STEPS], dtype=np.int64)
        return fs, ints


class Policy(abc.ABC):
    """A controller acting from the global state of one scenario (see the module docstring).

    Parameters
    ----------
    scenario : Scenario or str
        The scenario the policy is built for (or its registered ID); its team, dt and u_max
        fix what the policy may be used on (:meth:`check_scenario`).
    """

    #: short description shown in the evaluation reports
    description = ""
    #: whether one policy may serve a batch of the suite's perturbed seeds: it acts on each row
    #: of a batch exactly as on that row alone (no random draws or memory shared across rows, no
    #: batch-size-dependent arithmetic) and is built from the scenario's team, reference and
    #: weights only (not its obstacles, noise or the seed). Else every seed gets its own
    #: policy, called on its own row (:func:`formation_env.simulate_batch`). Checked for the
    #: built-in policies by ``tests/test_simulate_batch.py``.
    batches_rows: bool = False
    _blas_threads: int | None = DEFAULT_BLAS_THREADS
    _kernel_threads: int | None = DEFAULT_KERNEL_THREADS

    @property
    def blas_threads(self) -> int | None:
        """BLAS threads a call on 64 states or more may use (None: as BLAS is set;
        :mod:`formation_env.threads`). Checked when set: an integer >= 1 or None."""
        return self._blas_threads

    @blas_threads.setter
    def blas_threads(self, value: int | None) -> None:
        self._blas_threads = None if value is None else integer("blas_threads", value, low=1)

    @property
    def kernel_threads(self) -> int | None:
        """Threads a compiled call on 512 states or more is split across (None: as set around
        the call, else every CPU this process may use; 1: the caller's thread only;
        :mod:`formation_env.threads`). Checked when set: an integer >= 1 or None."""
        return self._kernel_threads

    @kernel_threads.setter
    def kernel_threads(self, value: int | None) -> None:
        self._kernel_threads = None if value is None else integer("kernel_threads", value, low=1)

    def __init__(self, scenario: Scenario | str) -> None:
        self.scenario = scenario = resolve_scenario(scenario)
        f = scenario.formation
        self.layout = StateLayout(f.n_vehicles, f.dim, scenario.n_obstacle_slots)
        #: label of the policy in results (its registry name when made by ``make_policy``)
        self.name = type(self).__name__

    def __call__(self, state) -> np.ndarray:
        arr, batched = self.layout.validate(state)
        with batch_threads(self.blas_threads, self.kernel_threads, arr.shape[0]):
            u = self._act(arr).u
        return u if batched else u[0]

    def act(self, state) -> PolicyStep:
        """Like calling the policy, but return every signal of the call (always batched)."""
        arr, _ = self.layout.validate(state)
        with batch_threads(self.blas_threads, self.kernel_threads, arr.shape[0]):
            return self._act(arr)

    def reset(self) -> None:  # noqa: B027 - a hook: most policies have no memory
        """Forget any memory (none by default); call it before a new episode."""

    def rollout_plan(self):
        """The law as the compiled episode loop runs it, or None (the default: step the array code).

        A policy whose every call the kernel of :mod:`formation_env.compiled.rollout` computes
        returns a :class:`RolloutPlan`; :func:`formation_env.simulate`
        then runs whole episodes compiled. The plan must give what ``act`` gives, to rounding
        (``tests/test_compiled.py`` checks every plan the package returns).
        """
        return None

    def safety_radius(self, obs_r) -> np.ndarray | None:
        """The distance [m] the policy keeps from the centre of obstacles of radius ``obs_r``.

        None for a policy that keeps no such distance (the default); figures and frames draw
        these circles.
        """
        return None

    def check_scenario(self, scenario: Scenario, where: str = "this scenario") -> None:
        """Refuse a scenario whose team, obstacle slots, dt or u_max differ from the policy's own.

        Raises
        ------
        PolicyMismatchError
            Naming what differs, the policy's value and the scenario's.
        """
        mine = self.scenario
        if scenario is mine:
            return
        diffs = []
        if scenario.formation._key != mine.formation._key:
            diffs.append(f"team (N = {mine.formation.n_vehicles}, m = {mine.formation.dim}, its offsets, "
                         f"edges and weights) vs N = {scenario.formation.n_vehicles}, m = {scenario.formation.dim}")
        if scenario.n_obstacle_slots != mine.n_obstacle_slots:
            diffs.append(f"obstacle slots {mine.n_obstacle_slots} vs {scenario.n_obstacle_slots}")
        for name in ("dt", "u_max"):
            if getattr(scenario, name) != getattr(mine, name):
                diffs.append(f"{name} {getattr(mine, name)} vs {getattr(scenario, name)}")
        if diffs:
            raise PolicyMismatchError(f"{type(self).__name__} was built for scenario {mine.id!r} and cannot act in "
                                      f"{where} ({scenario.id!r}): " + "; ".join(diffs)
                                      + ". Build the policy for the scenario it is used on.")

    @abc.abstractmethod
    def _act(self, states: np.ndarray) -> PolicyStep:
        """Every signal for validated states ``(B, state_dim)``."""

    def _saturate(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Commands clipped to ±u_max (the actuator limit) and which vehicles hit it."""
        lim = self.scenario.u_max
        return np.clip(u, -lim, lim), (np.abs(u) > lim).any(axis=-1)


class FunctionPolicy(Policy):
    """A plain function ``states (B, state_dim) -> accelerations (B, N, m)`` as a :class:`Policy`.

    The function's output must have shape ``(B, N, m)`` (or ``(N, m)`` for one state); it is
    never reshaped. ``reset`` is forwarded if the function's object has one.
    """

    description = "a user function of the global state"

    def __init__(self, scenario: Scenario, fn) -> None:
        super().__init__(scenario)
        if not callable(fn):
            raise ArgumentTypeError(f"policy must be a Policy or a callable, got {type(fn).__name__}")
        self.fn = fn
        self.name = getattr(fn, "__name__", type(fn).__name__)

    def reset(self) -> None:
        if callable(getattr(self.fn, "reset", None)):
            self.fn.reset()

    def _act(self, states):
        B, N, m = states.shape[0], self.layout.n, self.layout.m
        u = finite_array("the policy function's output", self.fn(states))  # no complex, bool or str
        if u.shape == (N, m) and B == 1:
            u = u[None]
        if u.shape != (B, N, m):
            raise ShapeError(f"the policy function must return accelerations of shape {(B, N, m)} "
                             f"(B states, N vehicles, m axes), got {u.shape}")
        none = np.zeros((B, N), bool)
        return PolicyStep(u=u, u_nominal=u, safety_active=none,
                          saturated=np.abs(u).max(axis=-1) >= self.scenario.u_max)


def as_policy(policy, scenario: Scenario, where: str = "this scenario") -> Policy:
    """``policy`` itself if it is a :class:`Policy` fit for ``scenario``, else a callable wrapped."""
    if isinstance(policy, Policy):
        policy.check_scenario(scenario, where)
        return policy
    return FunctionPolicy(scenario, policy)

