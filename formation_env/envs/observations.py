"""Local, fixed-size observations of each vehicle (the PettingZoo env's observation).

For vehicle i, with D the largest degree of the formation graph and k obstacle slots, the
observation (float32) is, in this order:

=================  ==========  ================================================================
entries            size        meaning
=================  ==========  ================================================================
``slot_error``     m           ``p_i - p_d,i``: own position error to its slot [m]
``velocity``       m           ``v_i`` [m/s]
``velocity_error`` m           ``v_i - v_ref`` [m/s]
``neighbours``     D (2m+1)    per neighbour j (graph order, zero-padded): relative formation
                               error ``(p_j - p_i) - (o_j - o_i)`` [m], relative velocity
                               ``v_j - v_i`` [m/s], mask (1 = a neighbour)
``obstacles``      k (2m+2)    the k nearest present obstacles whose surface is within the
                               sensing range, nearest first (zero-padded): relative position
                               ``c - p_i`` [m], relative velocity ``v_o - v_i`` [m/s], radius
                               [m], mask (1 = an obstacle)
``tracking``       2m          leader only (zeros for the others): ``p_0 - p_ref``, ``v_0 - v_ref``
``is_leader``      1           1 for the leader, else 0
``vehicles``       kv (2m+1)   only with ``k_vehicles = kv > 0``: the kv nearest other vehicles
                               whose centre is within the sensing range, nearest first
                               (zero-padded): relative position ``p_j - p_i`` [m], relative
                               velocity ``v_j - v_i`` [m/s], mask (1 = a vehicle)
``agent_id``       N           only with ``agent_id``: one-hot of the vehicle's index
=================  ==========  ================================================================

The last two are off by default. A policy shared by every vehicle sees, without them, the same
observation for two vehicles whose errors and obstacles agree, though their neighbours lie in
different directions; the nearest vehicles are also what the pair constraints of the reference
see.
"""

from __future__ import annotations

import numpy as np

from .._validate import flag, integer, positive
from ..errors import InvalidArgumentError
from ..sim.formation import Formation
from ..sim.geometry import Geometry, geometry, surface_distances


class ObservationLayout:
    """Builds the local observations of every vehicle of every row.

    Parameters
    ----------
    formation : Formation
    k_obstacles : int
        Obstacle slots per observation.
    sensing_range : float
        Largest surface distance [m] at which an obstacle is seen (centre distance for vehicles).
    k_vehicles : int
        Slots of nearest other vehicles per observation (0: none).
    agent_id : bool
        Append a one-hot of the vehicle's index.
    """

    def __init__(self, formation: Formation, k_obstacles: int = 3, sensing_range: float = 5.0,
                 k_vehicles: int = 0, agent_id: bool = False) -> None:
        self.formation = formation
        self.k = integer("k_obstacles", k_obstacles, low=0)
        self.sensing_range = positive("sensing_range", sensing_range)
        self.kv = integer("k_vehicles", k_vehicles, low=0)
        self.agent_id = flag("agent_id", agent_id)
        N, self.m = formation.n_vehicles, formation.dim
        self._nbrs = [formation.neighbours(i) for i in range(N)]
        self.D = max((len(n) for n in self._nbrs), default=0)
        self._indices: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._const = np.array([0.0, 1.0])

    def _gathers(self, kk: int) -> tuple[np.ndarray, np.ndarray]:
        """Indices ``(a, b)`` (N, dim) with ``obs[i] = F[a[i]] - F[b[i]]`` for ``kk`` filled slots.

        F, one row's features: ``[err (N, 2m), v (N, m), slots (N, kk, 2m+2), 0, 1]``, the
        slots already sorted and masked. Every entry is a difference of two features, exact
        (``x - 0``, ``1 - 0``, and the neighbour terms ``e_j - e_i``), whatever the batch size.
        """
        if kk not in self._indices:
            N, m, D, k, f = self.formation.n_vehicles, self.m, self.D, self.k, self.formation
            w = 2 * m + 2
            zero = 3 * N * m + N * kk * w
            one = zero + 1

            def err(i, c):
                return i * 2 * m + c

            def vel(i, a):
                return 2 * N * m + i * m + a

            a_all, b_all = [], []
            for i, n in enumerate(self._nbrs):
                a = [err(i, c) for c in range(m)] + [vel(i, c) for c in range(m)] + [err(i, m + c) for c in range(m)]
                b = [zero] * (3 * m)
                for j in range(D):
                    if j < len(n):
                        a += [err(n[j], c) for c in range(2 * m)] + [one]
                        b += [err(i, c) for c in range(2 * m)] + [zero]
                    else:
                        a += [zero] * (2 * m + 1)
                        b += [zero] * (2 * m + 1)
                for j in range(k):
                    a += [3 * N * m + (i * kk + j) * w + e for e in range(w)] if j < kk else [zero] * w
                    b += [zero] * w
                lead = i == f.leader
                a += [err(i, c) if lead else zero for c in range(2 * m)] + [one if lead else zero]
                b += [zero] * (2 * m + 1)
                a_all.append(a)
                b_all.append(b)
            self._indices[kk] = (np.array(a_all), np.array(b_all))
        return self._indices[kk]

    @classmethod
    def from_options(cls, formation: Formation, options) -> ObservationLayout:
        """The layout an :class:`~formation_env.EnvOptions` asks for."""
        return cls(formation, options.k_obstacles, options.sensing_range, options.k_vehicles, options.agent_id)

    @property
    def dim(self) -> int:
        """Length of one observation."""
        m = self.m
        base = 3 * m + self.D * (2 * m + 1) + self.k * (2 * m + 2) + 2 * m + 1
        return base + self.kv * (2 * m + 1) + (self.formation.n_vehicles if self.agent_id else 0)

    def names(self) -> list[str]:
        """A name for every entry, e.g. ``"neighbour_2.rel_velocity.y"``."""
        ax = "xyz"[: self.m]
        out = [f"slot_error.{a}" for a in ax] + [f"velocity.{a}" for a in ax]
        out += [f"velocity_error.{a}" for a in ax]
        for j in range(self.D):
            out += [f"neighbour_{j}.rel_error.{a}" for a in ax] + [f"neighbour_{j}.rel_velocity.{a}" for a in ax]
            out.append(f"neighbour_{j}.mask")
        for j in range(self.k):
            out += [f"obstacle_{j}.rel_position.{a}" for a in ax] + [f"obstacle_{j}.rel_velocity.{a}" for a in ax]
            out += [f"obstacle_{j}.radius", f"obstacle_{j}.mask"]
        out += [f"tracking.position.{a}" for a in ax] + [f"tracking.velocity.{a}" for a in ax]
        out.append("is_leader")
        for j in range(self.kv):
            out += [f"vehicle_{j}.rel_position.{a}" for a in ax] + [f"vehicle_{j}.rel_velocity.{a}" for a in ax]
            out.append(f"vehicle_{j}.mask")
        if self.agent_id:
            out += [f"agent_id.{i}" for i in range(self.formation.n_vehicles)]
        return out

    def build(self, p, v, p_d, v_d, obs_p, obs_v, obs_r, obs_present) -> np.ndarray:
        """Observations (B, N, dim) float32 from the arrays of :class:`~formation_env.sim.core.BatchCore`.

        ``p_d`` and ``v_d`` are the slots of one reference, as the core's: ``p_d = p_ref + o``
        and one ``v_d`` for every vehicle, so that neighbour terms are differences of errors.
        """
        return self.from_geometry(geometry(p, v, p_d, v_d, obs_p), v, obs_v, obs_r, obs_present, p=p)

    def from_geometry(self, g: Geometry, v, obs_v, obs_r, obs_present, surface=None, p=None) -> np.ndarray:
        """:meth:`build` from a state's :class:`~formation_env.sim.geometry.Geometry` (computed once per step).

        ``surface``: the vehicles' distances to the obstacles' surfaces, ``inf`` where absent,
        (B, N, K), as :meth:`~formation_env.sim.core.BatchCore.surfaces` gives; computed if None.
        ``p``: the positions (B, N, m), needed with ``k_vehicles``.
        """
        base = self._base(g, v, obs_v, obs_r, obs_present, surface)
        if not (self.kv or self.agent_id):
            return base
        if self.kv and p is None:
            raise InvalidArgumentError("k_vehicles needs the vehicles' positions: pass p")
        return np.concatenate([base] + self._extras(p, v), axis=2)

    def _extras(self, p, v) -> list[np.ndarray]:
        """The nearest vehicles' and the agent-id entries, (B, N, ...) float32 each."""
        B, N, m = p.shape
        out = []
        if self.kv:
            rel = p[:, None, :, :] - p[:, :, None, :]                   # rel[b, i, j] = p_j - p_i
            dist = np.linalg.norm(rel, axis=-1)
            dist[:, np.arange(N), np.arange(N)] = np.inf
            dist = np.where(dist <= self.sensing_range, dist, np.inf)
            take = min(self.kv, N - 1)
            order = np.argsort(dist, axis=2, kind="stable")[:, :, :take]
            bi, ni = np.arange(B)[:, None, None], np.arange(N)[None, :, None]
            seen = np.isfinite(dist[bi, ni, order])[..., None]
            slots = np.zeros((B, N, self.kv, 2 * m + 1))
            slots[:, :, :take, :m] = np.where(seen, rel[bi, ni, order], 0.0)
            slots[:, :, :take, m:2 * m] = np.where(seen, v[bi, order] - v[:, :, None, :], 0.0)
            slots[:, :, :take, 2 * m] = seen[..., 0]
            out.append(slots.reshape(B, N, -1).astype(np.float32))
        if self.agent_id:
            out.append(np.broadcast_to(np.eye(N, dtype=np.float32), (B, N, N)))
        return out

    def _base(self, g: Geometry, v, obs_v, obs_r, obs_present, surface) -> np.ndarray:
        """The entries every layout has (through ``is_leader``)."""
        B, N, m2 = g.err.shape
        m, K = m2 // 2, obs_v.shape[1]
        kk, w = min(self.k, K), m2 + 2
        a, b = self._gathers(kk)
        feat = np.empty((B, 3 * N * m + N * kk * w + 2))
        feat[:, :N * m2] = g.err.reshape(B, -1)
        feat[:, N * m2:3 * N * m] = v.reshape(B, -1)
        feat[:, -2:] = self._const
        if kk:
            if surface is None:
                surface = surface_distances(g.obs_dist, obs_r, obs_present)
            seen = surface <= self.sensing_range                                         # (B, N, K)
            # the slots are written straight into the features when no sorting is needed
            into = feat[:, 3 * N * m:-2].reshape(B, N, kk, w)
            slots = into if K == 1 else np.empty((B, N, K, w))
            slots[..., :m] = g.obs_rel
            np.subtract(obs_v[:, None], v[:, :, None], out=slots[..., m:m2])
            slots[..., m2] = obs_r[:, None, :]
            slots[..., m2 + 1] = 1.0
            if K == 1:
                into *= seen[..., None]
            else:  # nearest first
                order = np.argsort(np.where(seen, surface, np.inf), axis=2, kind="stable")[:, :, :kk]
                bi, ni = np.arange(B)[:, None, None], np.arange(N)[None, :, None]
                np.multiply(slots[bi, ni, order], seen[bi, ni, order][..., None], out=into)
        # take is faster than fancy indexing here, and a float64 difference cast afterwards faster
        # than a ufunc writing float32 (same values: one rounding to float32 either way)
        return (feat.take(a, axis=1) - feat.take(b, axis=1)).astype(np.float32)
