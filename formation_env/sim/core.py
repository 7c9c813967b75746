"""The batched simulation core behind every front end (simulate, PettingZoo, Gymnasium, vector).

B copies ("rows") of one scenario advance together as arrays; each row has its own random
generator, created when the row is reset with a seed and kept across later resets, so a row
seeded with s behaves exactly like a single environment seeded with s.

Array shapes (the contract of :mod:`formation_env.sim.dynamics`): positions and velocities
``(B, N, m)``, obstacles ``(B, K, m)``, times ``(B,)``.

What follows from a state (the desired slots, the obstacles now, the geometry, the surface
distances) is computed once per state and kept in one memo, emptied whenever the state changes; the
batch-size-specialised kernels are in :mod:`formation_env.sim.fastpaths`. A large batch's step
is one compiled pass that leaves in the memo what every step reads of the state reached: the
clearances, the next edge costs and the packed state, each handed out once, and the slot distances,
kept like the geometry's.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._validate import fits_in_memory, integer, real_array, seed_value
from ..errors import ArgumentTypeError, InvalidArgumentError, ShapeError
from . import obstacles as obstacle_arrays
from .dynamics import step as zoh_step
from .fastpaths import PAIRWISE_MAX_VEHICLES, EdgeRows, advance, nearest_vehicle_distance, pack_states, sq_norm
from .geometry import Geometry, geometry, surface_distances
from .scenario import Scenario, full_repr
from .state import StateLayout

#: what a row's scenario may change against the batch's (:meth:`BatchCore.reset`): the parts a
#: suite seed perturbs (the obstacles, drawn or placed, and the initial noise)
ROW_FIELDS = frozenset({"obstacles", "random_obstacles", "init_noise"})
#: relative slack of the action bound ±u_max (:meth:`BatchCore.check_action`): float32 rounding
ACTION_SLACK = 1e-6


class BatchCore:
    """B rows of ``scenario``: state, obstacles, running costs and contacts.

    Parameters
    ----------
    scenario : Scenario
    num_envs : int
        B, the number of rows.
    max_episode_steps : int, optional
        Truncation length; the scenario's ``n_steps`` by default.
    """

    def __init__(self, scenario: Scenario, num_envs: int = 1, *, max_episode_steps: int | None = None) -> None:
        if not isinstance(scenario, Scenario):
            raise ArgumentTypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        num_envs = integer("num_envs", num_envs, low=1)
        if max_episode_steps is None:
            max_episode_steps = scenario.n_steps
        max_episode_steps = integer("max_episode_steps", max_episode_steps, low=1)
        f = scenario.formation
        N, m, K = f.n_vehicles, f.dim, scenario.n_obstacle_slots
        # per row: state, obstacles and the step's temporaries (pairwise distances the largest);
        # per step: the tables of the reference and of one row's obstacles
        per_row = 8 * (40 * N * m + 4 * N * N + 12 * N * K + 8 * K * m)
        per_step = 8 * (3 * N * m + 3 * K * m)
        fits_in_memory(f"{num_envs} rows of {scenario.id!r} ({max(scenario.n_steps, max_episode_steps):,} steps)",
                       num_envs * per_row + (max(scenario.n_steps, max_episode_steps) + 1) * per_step,
                       "use fewer rows (num_envs) or a shorter episode")
        self.scenario = scenario
        self.B = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        self.N, self.m, self.K = N, m, K
        self.layout = StateLayout(self.N, self.m, self.K)
        B, N, m, K = self.B, self.N, self.m, self.K
        self.p = np.zeros((B, N, m))
        self.v = np.zeros((B, N, m))
        self.steps = np.zeros(B, dtype=np.int64)
        self.obs_center = np.zeros((B, K, m))
        self.obs_velocity = np.zeros((B, K, m))
        self.obs_radius = np.ones((B, K))
        self.obs_appear = np.zeros((B, K))
        self.rngs: list[np.random.Generator | None] = [None] * B
        #: each row's scenario with its random parts drawn (set by reset)
        self.realized: list[Scenario] = [scenario] * B
        self._r = scenario.control_weight                                               # R_ii = r I
        self._edges = EdgeRows(f.edges, f.running_weights, f.leader, scenario.leader_weight, N)
        self._memo: dict = {}      # what follows from the current state; emptied whenever it changes
        self._table: tuple | None = None        # the reference at every step (it depends on time only)
        self._obs_table: tuple | None = None    # one row's obstacles at every step (reset clears it)

    # ------------------------------------------------------------------ episodes
    def reset(self, rows=None, seeds=None, rngs=None, scenarios=None) -> None:
        """Start new episodes in ``rows`` (all by default).

        ``seeds`` (one per row, or None) create each row's generator anew; a row without a
        seed keeps its generator (a fresh, unseeded one the first time). ``rngs`` hands in
        generators directly (the Gymnasium env passes its ``np_random``). ``scenarios`` (one
        per row) draws a row's episode from another version of the core's scenario, one that
        differs in :data:`ROW_FIELDS` only (the suite's perturbed seeds run as one batch).
        """
        rows = np.arange(self.B) if rows is None else np.atleast_1d(rows)
        if scenarios is not None:
            if len(scenarios) != len(rows):
                raise InvalidArgumentError(f"scenarios must give one scenario per row reset ({len(rows)}), "
                                           f"got {len(scenarios)}")
            for sc in scenarios:
                self.check_row_scenario(sc)
        start = self.scenario.desired(0.0)[:2]           # every row's slots at t = 0 (rows share the reference)
        stacked_for = arr = None
        for n, row in enumerate(rows):
            if rngs is not None:
                self.rngs[row] = rngs[n]
            elif seeds is not None and seeds[n] is not None:
                self.rngs[row] = np.random.default_rng(seed_value("seed", seeds[n]))
            elif self.rngs[row] is None:
                self.rngs[row] = np.random.default_rng()
            rng = self.rngs[row]
            base = self.scenario if scenarios is None else scenarios[n]
            sc = self.realized[row] = base.realize(rng)
            self.p[row], self.v[row] = sc.initial_state(rng, slots=start)
            if sc is not stacked_for:                     # rows of a scenario without random parts share one
                arr, stacked_for = obstacle_arrays.stack(sc.obstacles, self.m), sc
            self.obs_center[row], self.obs_velocity[row] = arr["center"], arr["velocity"]
            self.obs_radius[row], self.obs_appear[row] = arr["radius"], arr["appear"]
            self.steps[row] = 0
        self._memo = {}
        self._obs_table = None

    def check_row_scenario(self, scenario) -> None:
        """Refuse a row's scenario that differs from the core's in more than :data:`ROW_FIELDS`.

        Everything else (the team, the reference, dt, the weights, the obstacle slots) is the
        core's for every row: its tables and costs are computed once for the batch.
        """
        if not isinstance(scenario, Scenario):
            raise ArgumentTypeError(f"a row's scenario must be a Scenario, got {type(scenario).__name__}")
        mine = self.scenario
        if scenario.n_obstacle_slots != mine.n_obstacle_slots:
            raise InvalidArgumentError(f"a row's scenario has {scenario.n_obstacle_slots} obstacle slots, the batch's "
                                       f"{mine.id!r} has {mine.n_obstacle_slots}: rows of one batch share their slots")
        for f in dataclasses.fields(Scenario):
            a, b = getattr(scenario, f.name), getattr(mine, f.name)
            if f.name not in ROW_FIELDS and not _same(a, b):
                raise InvalidArgumentError(
                    f"a row's scenario differs from the batch's {mine.id!r} in {f.name!r} ({a!r} vs {b!r}); rows of "
                    f"one batch may differ in {sorted(ROW_FIELDS)} only: run other scenarios in batches of their own")

    @property
    def t(self) -> np.ndarray:
        """Time of every row [s]: ``steps * dt`` (exact multiples, as in :func:`simulate`)."""
        return self.steps * self.scenario.dt

    def _desired_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference at every step of an episode, computed once (it depends on time only)."""
        if self._table is None:
            n = self.max_episode_steps + 1
            self._table = tuple(np.ascontiguousarray(x) for x in self.scenario.desired(np.arange(n) * self.scenario.dt))
            for x in self._table:
                x.setflags(write=False)
        return self._table

    def _derived(self) -> tuple:
        d = self._memo.get("derived")
        if d is None:
            d = self._memo["derived"] = self._time_dependent()
        return d

    def _time_dependent(self) -> tuple:
        """Desired slots, velocities, reference acceleration, obstacle positions and presence now."""
        p_tab, v_tab, a_tab = self._desired_table()
        if self.B == 1 and self.steps[0] < len(p_tab):
            # one row (the PettingZoo and Gymnasium envs): slices of tables of the whole episode; the
            # obstacle table holds the same products as at_time(t) below, for every step at once
            k = int(self.steps[0])
            if self._obs_table is None:
                self._obs_table = self.obstacle_table(len(p_tab) - 1)
            return (p_tab[k:k + 1], v_tab[k:k + 1], a_tab[k:k + 1], self._obs_table[0][:, k], self._obs_table[1][:, k])
        t = self.t
        if self.steps.max() < len(p_tab):
            p_d, v_d, a_ref = p_tab[self.steps], v_tab[self.steps], a_tab[self.steps]
        else:  # stepped past the episode length (allowed; truncation is the caller's)
            p_d, v_d, a_ref = self.scenario.desired(t)
        arrays = {"center": self.obs_center, "velocity": self.obs_velocity, "appear": self.obs_appear}
        pos, _, present = obstacle_arrays.at_time(arrays, t)
        return p_d, v_d, a_ref, pos, present

    def obstacle_table(self, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Every row's obstacle positions (B, steps + 1, K, m) and presence (B, steps + 1, K) at
        the times ``k dt``, k = 0 .. steps, as the states of those steps hold them."""
        t = np.arange(steps + 1) * self.scenario.dt
        arrays = {"center": self.obs_center[:, None], "velocity": self.obs_velocity[:, None],
                  "appear": self.obs_appear[:, None]}
        pos, _, present = obstacle_arrays.at_time(arrays, t[None, :])
        return pos, present

    def desired(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired slots and velocities (B, N, m), reference acceleration (B, m). Read-only use."""
        return self._derived()[:3]

    def obstacles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Obstacle positions, velocities (B, K, m) and presence (B, K) now. Read-only use."""
        d = self._derived()
        return d[3], self.obs_velocity, d[4]

    def geometry(self) -> Geometry:
        """Errors to the slots and obstacle distances of the current state, computed once per state."""
        g = self._memo.get("geometry")
        if g is None:
            p_d, v_d, _ = self.desired()
            g = self._memo["geometry"] = geometry(self.p, self.v, p_d, v_d, self.obstacles()[0],
                                                  vehicle_distances=self.B * self.N <= PAIRWISE_MAX_VEHICLES)
        return g

    def surfaces(self) -> np.ndarray:
        """Distances from every vehicle's centre to every obstacle's surface, (B, N, K). Read-only use.

        ``inf`` for an obstacle not present; computed once per state (contacts and observations).
        """
        d = self._memo.get("surfaces")
        if d is None:
            d = self._memo["surfaces"] = surface_distances(self.geometry().obs_dist, self.obs_radius,
                                                           self.obstacles()[2])
        return d

    def state(self) -> np.ndarray:
        """The global state of every row, (B, state_dim) float64 (see :mod:`formation_env.sim.state`)."""
        done = self._take("state")
        if done is not None:
            return done
        p_d, v_d, a_ref = self.desired()
        op, ov, pres = self.obstacles()
        return pack_states(self.layout, self.p, self.v, p_d, v_d, a_ref, op, ov, self.obs_radius, pres, self.t)

    def check_action(self, u, name: str = "action") -> np.ndarray:
        """Validated accelerations (B, N, m) float64: right shape, finite, within ±u_max."""
        # float64 arrays skip the conversion (the usual case); complex, bool and str are no accelerations
        arr = u if type(u) is np.ndarray and u.dtype == np.float64 else real_array(name, u)
        want = (self.B, self.N, self.m)
        if arr.shape != want:
            raise ShapeError(f"{name} must have shape {want}, got {arr.shape}")
        lim = self.scenario.u_max
        if np.abs(arr).max() <= lim * (1 + ACTION_SLACK):  # one test for the usual case (NaN fails it too)
            return arr
        if not np.all(np.isfinite(arr)):
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
            raise InvalidArgumentError(f"{name} contains {arr[idx]} at index {idx}; actions must be finite")
        over = np.abs(arr) > lim * (1 + ACTION_SLACK)
        if over.any():
            idx = tuple(int(i) for i in np.argwhere(over)[0])
            raise InvalidArgumentError(f"{name} has {arr[idx]:.6g} at index {idx}, outside the bound "
                                       f"±u_max = ±{lim:g} m/s^2 of the action space")
        return arr

    def step(self, u: np.ndarray) -> None:
        """Advance every row by one step with accelerations ``u`` (B, N, m) (already checked).

        Large batches take one compiled pass (:func:`~formation_env.sim.fastpaths.advance`) that
        also computes what a step reads of the state reached; they wait in the memo: the
        clearances, the next edge costs and the packed state each handed out once, the slot
        distances kept (as the geometry's are).
        """
        done = None
        if self.B * self.N > PAIRWISE_MAX_VEHICLES:
            obstacles = (self.obs_center, self.obs_velocity, self.obs_appear, self.obs_radius)
            done = advance(self.p, self.v, u, self.scenario.dt, self.steps + 1, self._desired_table(), obstacles,
                           self.scenario.vehicle_radius, self._edges, self.layout.dim)
        if done is None:
            self.p, self.v = zoh_step(self.p, self.v, u, self.scenario.dt)
            self._memo = {}
        else:
            self.p, self.v = done.p, done.v
            self._memo = {"slot": done.slot_dist, "state": done.state,
                          "edge_costs": (done.formation, done.tracking),
                          "clearances": (done.obstacle_clearance, done.vehicle_clearance)}
        self.steps += 1

    def _take(self, key: str):
        """A result :meth:`step` computed ahead, handed out once (the caller may keep or change it), or None."""
        return self._memo.pop(key, None)

    # ------------------------------------------------------------------ costs, contacts
    def running_costs(self, u: np.ndarray) -> dict[str, np.ndarray]:
        """Each player's running cost rate now, split in its terms, each (B, N).

        ``formation + tracking = e^T G_i e`` (thesis eq. 14/18 in error coordinates; the
        tracking term is the leader's ``g |z_leader - z_ref|^2``), ``control = u_i^T R_ii u_i``.
        """
        ahead = self._take("edge_costs")
        formation, tracking = self._edges.costs(self.geometry().err) if ahead is None else ahead
        return {"formation": formation, "tracking": tracking, "control": self._r * sq_norm(u)}

    def clearances(self) -> tuple[np.ndarray, np.ndarray]:
        """Smallest clearance of every vehicle to a present obstacle and to another vehicle, (B, N).

        Clearances are surface to surface (vehicles are discs of ``vehicle_radius``); ``inf``
        where there is nothing to be near. Negative means contact.
        """
        ahead = self._take("clearances")
        if ahead is not None:
            return ahead
        rv, p, B, N = self.scenario.vehicle_radius, self.p, self.B, self.N
        if self.K:
            obs = np.minimum.reduce(self.surfaces() - rv, axis=2)                     # absent: inf
        else:
            obs = np.full((B, N), np.inf)
        if N < 2:
            return obs, np.full((B, N), np.inf)
        g = self.geometry()
        if g.veh_dist is not None:  # small batches: distances of the geometry, few calls
            return obs, np.minimum.reduce(g.veh_dist, axis=2) - 2 * rv
        return obs, nearest_vehicle_distance(p) - 2 * rv

    def slot_errors(self) -> np.ndarray:
        """Distance of every vehicle from its desired slot [m], (B, N)."""
        ahead = self._memo.get("slot")
        return self.geometry().slot_dist if ahead is None else ahead


def _same(a, b) -> bool:
    """Whether two scenario fields are equal in every entry (their full reprs; arrays in full)."""
    return a is b or full_repr(a) == full_repr(b)
