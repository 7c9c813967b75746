"""Formation descriptions: desired offsets, a directed graph and its edge weights.

A :class:`Formation` says where each vehicle should sit relative to the leader and which
pairs of vehicles are coupled in the game. Offsets are fixed in the world frame, as in the
thesis: the formation does **not** rotate with the leader's heading.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .._validate import MAX_MAGNITUDE, finite_array, frozen, integer, positive, text
from ..errors import ArgumentTypeError, DisconnectedGraphError, InvalidArgumentError, ShapeError


@dataclass(frozen=True, eq=False)
class Formation:
    """A validated, immutable formation.

    Parameters
    ----------
    offsets : array_like, shape (N, m)
        Desired position of every vehicle relative to the leader's reference [m]. The
        leader's own row must be zero. m is 1, 2 or 3.
    edges : sequence of (tail, head)
        Directed edges of the formation graph (vehicle indices). The direction only fixes
        the sign of the incidence matrix; costs do not depend on it. The graph, read as
        undirected, must be connected (thesis assumption 5.2).
    running_weights : sequence of float, optional
        lambda_k > 0 of each edge in the running cost (thesis eq. 14). Default 1.
    terminal_weights : sequence of float, optional
        w_k > 0 of each edge in the terminal cost (thesis eq. 13). Default 1.
    leader : int, optional
        Index of the leader, the vehicle that tracks the reference. Default 0.
    name : str, optional
        A label for plots and tables.
    """

    offsets: np.ndarray
    edges: tuple[tuple[int, int], ...]
    running_weights: tuple[float, ...] | None = None
    terminal_weights: tuple[float, ...] | None = None
    leader: int = 0
    name: str = "custom"
    _key: bytes = field(init=False, repr=False)

    def __post_init__(self) -> None:
        offsets = finite_array("offsets", self.offsets, ndim=2, max_abs=MAX_MAGNITUDE)
        n, m = offsets.shape
        if n < 1:
            raise ShapeError("offsets must have at least one row (one vehicle)")
        if m not in (1, 2, 3):
            raise ShapeError(f"offsets must have 1, 2 or 3 columns (m), got {m}")
        leader = integer("leader", self.leader, low=0, high=n - 1)
        text("name", self.name)
        if np.any(offsets[leader] != 0.0):
            raise InvalidArgumentError(
                f"the leader's offset must be zero (offsets are relative to the leader), "
                f"got {offsets[leader].tolist()}"
            )
        edges = _check_edges(self.edges, n)
        q = len(edges)
        lam = _check_weights("running_weights", self.running_weights, q)
        w = _check_weights("terminal_weights", self.terminal_weights, q)
        _check_connected(n, edges)
        set_ = object.__setattr__
        set_(self, "offsets", frozen(offsets))
        set_(self, "edges", edges)
        set_(self, "running_weights", lam)
        set_(self, "terminal_weights", w)
        set_(self, "leader", int(leader))
        key = offsets.tobytes() + np.array(edges, dtype=np.int64).tobytes()
        key += np.array(lam + w, dtype=float).tobytes() + bytes([leader % 256, m])
        set_(self, "_key", key)

    # ------------------------------------------------------------------ derived
    @property
    def n_vehicles(self) -> int:
        """Number of vehicles N."""
        return self.offsets.shape[0]

    @property
    def dim(self) -> int:
        """Spatial dimension m."""
        return self.offsets.shape[1]

    @property
    def incidence(self) -> np.ndarray:
        """Incidence matrix (N, q): -1 at an edge's tail, +1 at its head (thesis 5.2)."""
        inc = np.zeros((self.n_vehicles, len(self.edges)))
        for k, (tail, head) in enumerate(self.edges):
            inc[tail, k] = -1.0
            inc[head, k] = 1.0
        return inc

    def neighbours(self, i: int) -> tuple[int, ...]:
        """Vehicles sharing an edge with vehicle ``i``, sorted."""
        out = {b if a == i else a for a, b in self.edges if i in (a, b)}
        return tuple(sorted(out))

    @property
    def adjacency(self) -> np.ndarray:
        """Symmetric boolean adjacency (N, N)."""
        adj = np.zeros((self.n_vehicles,) * 2, dtype=bool)
        for a, b in self.edges:
            adj[a, b] = adj[b, a] = True
        return adj

    def laplacian(self, weights: str = "running") -> np.ndarray:
        """Weighted Laplacian ``Inc diag(weights) Inc^T`` (thesis eq. 7)."""
        wts = self.running_weights if weights == "running" else self.terminal_weights
        inc = self.incidence
        return inc @ np.diag(wts) @ inc.T

    def shape_error(self, positions: np.ndarray) -> np.ndarray:
        """Per-edge formation error ``|(p_h - p_t) - (o_h - o_t)|`` [m].

        ``positions`` is shaped (..., N, m); the result (..., q). It does not depend on
        where the formation is, only on its shape.
        """
        tails = np.array([e[0] for e in self.edges], dtype=int)
        heads = np.array([e[1] for e in self.edges], dtype=int)
        rel = positions[..., heads, :] - positions[..., tails, :]
        want = self.offsets[heads] - self.offsets[tails]
        return np.linalg.norm(rel - want, axis=-1)

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Formation) and self._key == other._key


def _check_edges(edges, n: int) -> tuple[tuple[int, int], ...]:
    """Edges as int pairs; a float, str or bool index is refused, not truncated."""
    if isinstance(edges, (str, bytes)) or not hasattr(edges, "__iter__"):
        raise ArgumentTypeError(f"edges must be a sequence of (tail, head) index pairs, got {edges!r}")
    out = []
    for k, e in enumerate(edges):
        if isinstance(e, (str, bytes)) or not hasattr(e, "__len__") or len(e) != 2:
            raise ArgumentTypeError(f"edges[{k}] must be a (tail, head) pair of vehicle indices, got {e!r}")
        out.append((integer(f"edges[{k}][0]", e[0]), integer(f"edges[{k}][1]", e[1])))
    out = tuple(out)
    seen = set()
    for a, b in out:
        if not (0 <= a < n and 0 <= b < n):
            raise InvalidArgumentError(f"edge ({a}, {b}) names a vehicle outside [0, {n - 1}]")
        if a == b:
            raise InvalidArgumentError(f"edge ({a}, {b}) is a self-loop; the graph has no loops")
        pair = (min(a, b), max(a, b))
        if pair in seen:
            raise InvalidArgumentError(f"edge ({a}, {b}) is given twice (in either direction)")
        seen.add(pair)
    return out


def _check_weights(name: str, weights, q: int) -> tuple[float, ...]:
    if weights is None:
        return (1.0,) * q
    if isinstance(weights, (str, bytes)) or not hasattr(weights, "__len__"):
        raise ArgumentTypeError(f"{name} must be a sequence of one number per edge, got {weights!r}")
    vals = tuple(weights)
    if len(vals) != q:
        raise ShapeError(f"{name} must have one entry per edge ({q}), got {len(vals)}")
    return tuple(positive(f"{name}[{k}]", x) for k, x in enumerate(vals))


def _check_connected(n: int, edges) -> None:
    adj = [[] for _ in range(n)]
    for a, b in edges:
        adj[a].append(b)
        adj[b].append(a)
    seen = {0}
    todo = deque([0])
    while todo:
        for j in adj[todo.popleft()]:
            if j not in seen:
                seen.add(j)
                todo.append(j)
    if len(seen) != n:
        missing = sorted(set(range(n)) - seen)
        raise DisconnectedGraphError(
            f"the formation graph is not connected: vehicles {missing} cannot be reached "
            f"from vehicle 0 (the game needs a connected graph, thesis assumption 5.2)"
        )


# ---------------------------------------------------------------------- constructors
def _planar(points: list[tuple[float, float]], m: int) -> np.ndarray:
    arr = np.array(points, dtype=float)
    if m == 2:
        return arr
    if m == 3:
        return np.hstack([arr, np.zeros((len(arr), 1))])
    raise InvalidArgumentError(f"m must be 2 or 3 for this constructor, got {m}")


def triangle(rows: int = 4, spacing: float = 1.0, *, m: int = 2) -> Formation:
    """Triangle with the leader at the apex, heading +x (thesis Fig. 7.1 for rows=4).

    Row r (0 = apex) holds r + 1 vehicles, numbered row by row, in increasing y within a
    row; rows are ``spacing * sqrt(3) / 2`` apart, so every lattice link is ``spacing`` long.
    Each vehicle is linked to its lattice neighbours: the next one in its row and the two
    below it. ``rows=4`` gives the thesis's 10 vehicles and 18 edges; the
    thesis's edge weights (its Fig. 7.1) are not in the text, so all weights are 1.
    """
    rows = integer("rows", rows, low=1)
    s = positive("spacing", spacing)
    index, points = {}, []
    for r in range(rows):
        for j in range(r + 1):
            index[r, j] = len(points)
            points.append((-r * s * math.sqrt(3) / 2, (j - r / 2) * s))
    edges = []
    for r in range(rows):
        for j in range(r + 1):
            if j < r:
                edges.append((index[r, j], index[r, j + 1]))
            if r + 1 < rows:
                edges.append((index[r, j], index[r + 1, j]))
                edges.append((index[r, j], index[r + 1, j + 1]))
    return Formation(_planar(points, m), tuple(edges), name=f"triangle{rows}")


def line(n: int, spacing: float = 1.0, *, abreast: bool = True, m: int = 2) -> Formation:
    """``n`` vehicles in a line, linked as a chain; the leader (0) at one end.

    ``abreast=True`` puts them side by side (along -y); ``False`` puts them in a column
    behind the leader (along -x).
    """
    n = integer("n", n, low=1)
    s = positive("spacing", spacing)
    pts = [(0.0, -i * s) if abreast else (-i * s, 0.0) for i in range(n)]
    return Formation(_planar(pts, m), tuple((i, i + 1) for i in range(n - 1)), name=f"line{n}")


def wedge(arm: int = 2, spacing: float = 1.0, angle_deg: float = 30.0, *, m: int = 2) -> Formation:
    """A V (wedge) of ``2 * arm + 1`` vehicles: the leader at the tip, two arms behind it.

    Each arm is a chain from the leader; the two vehicles at the same depth are linked too,
    so the V keeps its opening. ``angle_deg`` is the half-angle of the V from the -x axis.
    """
    arm = integer("arm", arm, low=1)
    s = positive("spacing", spacing)
    ang = positive("angle_deg", angle_deg)
    if ang >= 90:
        raise InvalidArgumentError(f"angle_deg must be in (0, 90), got {angle_deg!r}")
    c, sn = math.cos(math.radians(ang)), math.sin(math.radians(ang))
    pts, edges = [(0.0, 0.0)], []
    for k in range(1, arm + 1):
        left, right = len(pts), len(pts) + 1
        pts += [(-k * s * c, k * s * sn), (-k * s * c, -k * s * sn)]
        prev_l, prev_r = (0, 0) if k == 1 else (left - 2, right - 2)
        edges += [(prev_l, left), (prev_r, right), (left, right)]
    return Formation(_planar(pts, m), tuple(edges), name=f"wedge{2 * arm + 1}")


def grid(rows: int = 3, cols: int = 3, spacing: float = 1.0, *, m: int = 2) -> Formation:
    """A ``rows x cols`` grid, 4-neighbour links, the leader at the front-left corner."""
    rows, cols = integer("rows", rows, low=1), integer("cols", cols, low=1)
    s = positive("spacing", spacing)
    pts = [(-r * s, -c * s) for r in range(rows) for c in range(cols)]
    edges = []
    for r in range(rows):
        for c in range(cols):
            i = r * cols + c
            if c + 1 < cols:
                edges.append((i, i + 1))
            if r + 1 < rows:
                edges.append((i, i + cols))
    return Formation(_planar(pts, m), tuple(edges), name=f"grid{rows}x{cols}")
