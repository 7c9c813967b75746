"""Thesis-style figures of a recorded run (matplotlib, imported lazily, works headless).

* :func:`phase_plane`: paths, formation snapshots and obstacles (thesis Figs. 7.2, 7.9 ...);
  several panels (A, B, C, D) at successive times when an obstacle moves or appears.
* :func:`position_errors`: X and Y position errors ``p_i - p_d,i`` per vehicle (Figs. 7.3/7.4).
* :func:`leader_controls`: the leader's command, its Nash part, and when NSB is in charge
  (Figs. 7.12, 7.16 ...).
* :func:`clearances`: clearance to obstacles and between vehicles against time.
* :func:`formation_graph`: the formation's graph, its leader, edges and weights (Fig. 7.1).
* :func:`animate`: a GIF of the run that follows the team.
* :func:`compare`: several policies on one scenario side by side (paths, formation error).
* :func:`summary_scatter`: one point per policy, minimum clearance against formation error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..progress import Progress


def _mpl():
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle
    except ImportError as exc:  # pragma: no cover - matplotlib is a runtime dependency
        raise ImportError("plotting needs matplotlib: pip install matplotlib") from exc
    return Figure, FigureCanvasAgg, Circle


def _figure(*args, **kw):
    Figure, Canvas, _ = _mpl()
    fig = Figure(*args, **kw)
    Canvas(fig)
    return fig


def _colors(n):
    import matplotlib

    cmap = matplotlib.colormaps["tab10" if n <= 10 else "viridis"]
    return [cmap(i if n <= 10 else i / max(n - 1, 1)) for i in range(n)]


#: slot error [m] below which the team counts as back in formation (the metrics' recovery threshold)
RECOVERED = 0.05


_SERIES: dict[int, tuple] = {}  # id(res) -> (res, series): each frame of a GIF reads them


def clearance_series(res) -> tuple[np.ndarray, np.ndarray]:
    """Per step: every vehicle's least surface gap to a present obstacle (S+1, N), and the least
    gap between two vehicles (S+1,) [m]; ``inf`` where there is nothing to measure."""
    hit = _SERIES.get(id(res))
    if hit is not None and hit[0] is res:
        return hit[1]
    if len(_SERIES) > 8:
        _SERIES.clear()
    out = _SERIES[id(res)] = (res, _clearance_series(res))
    return out[1]


def _clearance_series(res) -> tuple[np.ndarray, np.ndarray]:
    S1, N = res.p.shape[:2]
    r = res.scenario.vehicle_radius
    if res.obs_r.size:
        d = np.linalg.norm(res.p[:, :, None] - res.obs_p[:, None], axis=-1) - res.obs_r - r
        obs = np.where(res.obs_present[:, None], d, np.inf).min(axis=2)
    else:
        obs = np.full((S1, N), np.inf)
    if N > 1:
        dv = np.linalg.norm(res.p[:, :, None] - res.p[:, None], axis=-1) + np.where(np.eye(N, dtype=bool), np.inf, 0)
        veh = dv.min(axis=(1, 2)) - 2 * r
    else:
        veh = np.full(S1, np.inf)
    return obs, veh


def key_moments(res) -> list[tuple[str, int]]:
    """The moments an engineer looks at: ``(name, step)`` for first activation, closest approach,
    release and recovered (those that happen), in time order, distinct.

    Without any safety activation the closest approach alone (and the end) is given.
    """
    S = len(res.t) - 1
    obs, veh = clearance_series(res)
    least = np.minimum(obs.min(axis=1), veh)
    closest = int(np.argmin(least)) if np.isfinite(least).any() else S // 2
    active = res.safety_active.any(axis=1)
    out = []
    if active.any():
        first = int(np.flatnonzero(active)[0])
        release = int(np.flatnonzero(active)[-1]) + 1
        out += [("first activation", first), ("closest approach", closest), ("release", min(release, S))]
        slot = np.linalg.norm(res.p - res.p_d, axis=-1).max(axis=1)
        back = np.flatnonzero(slot[release:] < RECOVERED) if release <= S else np.array([], int)
        out.append(("recovered", release + int(back[0])) if back.size else ("end (not recovered)", S))
    else:
        out += [("closest approach", closest), ("end", S)]
    seen, moments = set(), []
    for name, k in sorted(out, key=lambda x: x[1]):
        if k not in seen:
            seen.add(k)
            moments.append((name, k))
    return moments


def _legend_handles(res, *, leader_only: bool = False):
    """Proxy artists for every kind of mark of :func:`_draw_state` that the run has."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    colors = _colors(res.p.shape[1])
    f = res.scenario.formation
    h = [Line2D([], [], color=colors[i], marker="o", mec="k", mew=0.4, ms=5, lw=0.9,
                label=f"vehicle {i}" + (" (leader)" if i == f.leader else "")) for i in range(f.n_vehicles)]
    h.append(Line2D([], [], color="0.4", marker="x", ls="none", ms=5, label="desired slot"))
    h.append(Line2D([], [], color="0.55", lw=0.6, label="formation edge"))
    if res.obs_r.size:
        h.append(Patch(color="0.25", alpha=0.55, label="obstacle"))
        if res.safety_radius is not None:
            h.append(Line2D([], [], color="0.25", ls="--", lw=0.7, label="safety circle d"))
        if np.ptp(res.obs_p, axis=0).max() > 0:
            h.append(Line2D([], [], color="tab:purple", marker=">", lw=1.0, ms=4, label="obstacle velocity (× 2 s)"))
    obs, veh = clearance_series(res)
    if (obs < 0).any() or (veh < 0).any():
        h.append(Line2D([], [], color="red", marker="X", ls="none", ms=7, label="contact"))
    return h


def _draw_state(ax, res, k: int, colors, *, trail_from: int = 0, obstacles: bool = True,
                time_label: str | None = None) -> None:
    """Paths up to step ``k``, the team (with its edges and desired slots) and the obstacles at ``k``."""
    _, _, Circle = _mpl()
    f = res.scenario.formation
    for i in range(f.n_vehicles):
        ax.plot(res.p[trail_from:k + 1, i, 0], res.p[trail_from:k + 1, i, 1], lw=0.9, color=colors[i])
    for a, b in f.edges:
        ax.plot(res.p[k, [a, b], 0], res.p[k, [a, b], 1], color="0.55", lw=0.6, zorder=2)
    ax.scatter(res.p[k, :, 0], res.p[k, :, 1], c=colors, s=18, zorder=3, edgecolors="k", linewidths=0.4)
    ax.scatter(res.p_d[k, :, 0], res.p_d[k, :, 1], marker="x", c="0.4", s=12, zorder=2, linewidths=0.7)
    obs, veh = clearance_series(res)
    touching = (obs[k] < 0) | (veh[k] < 0)
    if touching.any():
        ax.scatter(res.p[k, touching, 0], res.p[k, touching, 1], marker="X", c="red", s=60, zorder=4)
    if time_label:
        top = res.p[k, :, 1].argmax()
        ax.annotate(time_label, res.p[k, top, :2], textcoords="offset points", xytext=(0, 7), ha="center",
                    fontsize=7, color="0.2", zorder=5)
    if obstacles:
        _draw_obstacles(ax, res, k)


def _draw_obstacles(ax, res, k: int) -> None:
    _, _, Circle = _mpl()
    for j in range(res.obs_r.size):
        if not res.obs_present[k, j]:
            continue
        c = res.obs_p[k, j, :2]
        ax.add_patch(Circle(c, res.obs_r[j], color="0.25", alpha=0.55, zorder=1))
        if res.safety_radius is not None:
            ax.add_patch(Circle(c, res.safety_radius[j], fill=False, ls="--", lw=0.7, color="0.25", zorder=1))
        step = min(k, len(res.t) - 2)
        vel = (res.obs_p[step + 1, j, :2] - res.obs_p[step, j, :2]) / res.scenario.dt
        if np.linalg.norm(vel) > 0:
            ax.annotate("", c + 2.0 * vel, c, arrowprops=dict(arrowstyle="->", color="tab:purple", lw=1.0), zorder=4)


def _limits(res, steps) -> tuple[np.ndarray, np.ndarray]:
    """x-y limits that hold the paths between the first and last of ``steps`` and every safety circle then."""
    win = slice(int(min(steps)), int(max(steps)) + 1)
    pts = [res.p[win, :, :2].reshape(-1, 2), res.p_d[win, :, :2].reshape(-1, 2)]
    if res.obs_r.size:
        reach = res.obs_r if res.safety_radius is None else np.maximum(res.obs_r, res.safety_radius)
        for k in steps:
            here = res.obs_present[k]
            pts += [res.obs_p[k, here, :2] + reach[here, None], res.obs_p[k, here, :2] - reach[here, None]]
    pts = np.vstack(pts)
    return pts.min(axis=0) - 1.0, pts.max(axis=0) + 1.0


def _frame(ax, lo, hi, fontsize=None) -> None:
    """An x-y panel: limits ``lo``-``hi``, equal axes, labels, a grid."""
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]", fontsize=fontsize)
    ax.set_ylabel("y [m]", fontsize=fontsize)
    ax.grid(alpha=0.3)


def phase_plane(res, path=None, *, panels: int | None = None):
    """Phase plane (x-y) of a run; returns the figure and saves it if ``path`` is given.

    With moving or appearing obstacles, one panel per key moment (:func:`key_moments`: first
    activation, closest approach, release, recovered); with static ones, one panel with the
    team drawn at those moments, each labelled with its time. Dashed circles are the safety
    circles the run's policy keeps; crosses the desired slots; arrows the obstacles'
    velocities (the distance covered in 2 s); red crosses mark a vehicle in contact.
    """
    colors = _colors(res.p.shape[1])
    moments = key_moments(res)
    dynamic = bool(res.obs_r.size) and (np.ptp(res.obs_p, axis=0).max() > 0 or not res.obs_present.all())
    panels = panels or (len(moments) if dynamic else 1)
    if panels > 1:
        moments = moments[:panels]
    steps = [k for _, k in moments]
    if panels > 1:
        cols = 2
        rows = int(np.ceil(panels / cols))
        fig = _figure(figsize=(6.5 * cols, 2.5 * rows + 0.9), layout="constrained")
        axes = fig.subplots(rows, cols, squeeze=False).ravel()
        lo, hi = _limits(res, [max(steps[0] - 20, 0)] + steps)
        for n, (name, k) in enumerate(moments):
            _draw_state(axes[n], res, k, colors, trail_from=max(steps[0] - 20, 0))
            axes[n].set_title(f"({'ABCDEFGH'[n]}) {name}, t = {res.t[k]:.1f} s", fontsize=9)
            _frame(axes[n], lo, hi)
        for ax in axes[panels:]:
            ax.set_visible(False)
        fig.suptitle(f"{res.scenario.id}: phase plane at the key moments")
    else:
        fig = _figure(figsize=(11.0, 4.2), layout="constrained")
        ax = fig.subplots()
        S = len(res.t) - 1
        shown = [k for _, k in moments]
        if res.t[S] - res.t[max(shown)] > 2.0:  # the end too, unless a moment is about there
            shown.append(S)
        for i in range(res.p.shape[1]):         # whole paths once, the team at each moment
            ax.plot(res.p[:, i, 0], res.p[:, i, 1], lw=0.9, color=colors[i])
        for k in shown:
            _draw_state(ax, res, k, colors, trail_from=k, obstacles=False, time_label=f"{res.t[k]:.1f} s")
        _draw_obstacles(ax, res, steps[0] if res.obs_r.size else S)   # static: drawn once
        lo, hi = _limits(res, [0, S])
        _frame(ax, lo, hi)
        ax.set_title(f"{res.scenario.id}: phase plane (team at " + ", ".join(n for n, _ in moments) + ")",
                     fontsize=9)
    fig.legend(handles=_legend_handles(res), fontsize=7, ncol=7, loc="outside lower center")
    return _save(fig, path)


def position_errors(res, path=None):
    """X and Y position errors of every vehicle against time; shaded where any safety task is in charge."""
    colors = _colors(res.p.shape[1])
    err = res.p - res.p_d
    m = err.shape[2]
    fig = _figure(figsize=(7.5, 2.6 * m), layout="constrained")
    axes = fig.subplots(m, 1, sharex=True, squeeze=False).ravel()
    active = res.safety_active.any(axis=1)
    for a, ax in enumerate(axes):
        for i in range(err.shape[1]):
            ax.plot(res.t, err[:, i, a], color=colors[i], lw=0.9, label=f"{i}")
        if active.any():
            ax.fill_between(res.t[:-1], 0, 1, where=active, transform=ax.get_xaxis_transform(), color="tab:red",
                            alpha=0.1, lw=0, label="a safety task in charge")
        ax.set_ylabel(f"{'XYZ'[a]} error [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(title="vehicle", fontsize=6, ncol=6)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{res.scenario.id}: position errors p_i - p_d,i")
    return _save(fig, path)


def leader_controls(res, path=None, *, applied: str = "applied (Nash + NSB)"):
    """The leader's commanded acceleration and its Nash part; shaded where NSB is in charge.

    ``applied`` labels the applied command: in leader mode NSB shapes the leader's reference
    and the Nash law tracks it (the CLI says so). The actuator bound ±u_max is drawn when it is
    within reach of the signals, else noted in the title.
    """
    ld = res.scenario.formation.leader
    t = res.t[:-1]
    m = res.u.shape[2]
    lim = res.scenario.u_max
    active = res.safety_active[:, ld]
    fig = _figure(figsize=(7.5, 2.2 * (m + 1)), layout="constrained")
    axes = fig.subplots(m + 1, 1, sharex=True).ravel()
    peak = max(np.abs(res.u[:, ld]).max(), np.abs(res.u_nominal[:, ld]).max(), 1e-9)
    bound_shown = lim <= 3 * peak
    for a in range(m):
        ax = axes[a]
        ax.plot(t, res.u_nominal[:, ld, a], lw=0.9, ls="--", label="Nash (receding horizon)")
        ax.plot(t, res.u[:, ld, a], lw=1.1, label=applied)
        ax.fill_between(t, 0, 1, where=active, transform=ax.get_xaxis_transform(), color="tab:red",
                        alpha=0.15, lw=0, label="NSB in charge")
        if bound_shown:
            for sign in (1, -1):
                ax.axhline(sign * lim, color="k", lw=0.8, ls=":", label="±u_max" if sign > 0 else None)
        ax.set_ylabel(f"u_{'xyz'[a]} [m/s²]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    axes[m].step(t, active.astype(int), where="post", color="tab:red")
    axes[m].set_yticks([0, 1], ["Nash formation", "NSB obstacle"])
    axes[m].set_ylim(-0.3, 1.3)
    axes[m].set_ylabel("task in charge")
    axes[m].grid(alpha=0.3)
    axes[m].set_xlabel("t [s]")
    note = "" if bound_shown else f"\n(the bound ±u_max = ±{lim:g} m/s² is off the scale)"
    fig.suptitle(f"{res.scenario.id}: control signals of the leader (vehicle {ld}){note}", fontsize=10)
    return _save(fig, path)


def clearances(res, path=None):
    """Clearance against time: every vehicle's least surface gap to an obstacle, the team's least,
    and the least gap between two vehicles; 0 is contact, the dashed line the safety circle's gap."""
    colors = _colors(res.p.shape[1])
    obs, veh = clearance_series(res)
    fig = _figure(figsize=(7.5, 3.6), layout="constrained")
    ax = fig.subplots()
    for i in range(obs.shape[1]):
        ax.plot(res.t, obs[:, i], color=colors[i], lw=0.7, alpha=0.8)
    if np.isfinite(obs).any():
        ax.plot(res.t, obs.min(axis=1), color="k", lw=1.6, label="least to an obstacle (team)")
    if np.isfinite(veh).any():
        ax.plot(res.t, veh, color="tab:blue", lw=1.2, ls="-.", label="least between two vehicles")
    if res.safety_radius is not None and res.obs_r.size:
        gap = float(np.min(res.safety_radius - res.obs_r)) - res.scenario.vehicle_radius
        ax.axhline(gap, color="0.3", ls="--", lw=0.8, label=f"safety circle (gap {gap:.2f} m, smallest)")
    ax.axhline(0.0, color="red", lw=1.0, label="contact")
    shown = np.concatenate([obs[np.isfinite(obs)], veh[np.isfinite(veh)]])
    top = min(float(np.percentile(shown, 90)) if shown.size else 1.0, 6.0)
    ax.set_ylim(min(-0.2, float(shown.min()) - 0.1 if shown.size else -0.2), max(top, 1.0))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("surface-to-surface clearance [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    least = float(shown.min()) if shown.size else np.inf
    ax.set_title(f"{res.scenario.id}: clearances (thin: each vehicle; least {least:.3f} m)", fontsize=9)
    return _save(fig, path)


def formation_graph(formation, path=None, *, title: str | None = None):
    """The formation's graph (thesis Fig. 7.1): slots, the leader, numbered edges and their weights."""
    fig = _figure(figsize=(5.5, 4.5), layout="constrained")
    ax = fig.subplots()
    off = formation.offsets[:, :2] if formation.dim >= 2 else np.c_[formation.offsets, np.zeros(formation.n_vehicles)]
    for k, (a, b) in enumerate(formation.edges):
        ax.annotate("", off[b], off[a], arrowprops=dict(arrowstyle="-|>", color="0.4", lw=1.0,
                                                        shrinkA=9, shrinkB=9))
        mid = (off[a] + off[b]) / 2
        lam, w = formation.running_weights[k], formation.terminal_weights[k]
        text = f"e{k}" + ("" if lam == w == 1.0 else f" (λ={lam:g}, w={w:g})")
        ax.annotate(text, mid, fontsize=7, color="tab:blue", ha="center", va="center",
                    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))
    colors = ["tab:red" if i == formation.leader else "tab:gray" for i in range(formation.n_vehicles)]
    ax.scatter(off[:, 0], off[:, 1], s=260, c=colors, edgecolors="k", zorder=3)
    for i, (x, y) in enumerate(off):
        ax.annotate(str(i), (x, y), ha="center", va="center", color="white", fontsize=9, weight="bold", zorder=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.15)
    ax.set_xlabel("x offset from the leader [m]")
    ax.set_ylabel("y offset [m]")
    ax.grid(alpha=0.3)
    ax.set_title(title or f"formation '{formation.name}': {formation.n_vehicles} vehicles, "
                 f"{len(formation.edges)} edges\n(red: the leader; arrows run tail → head)", fontsize=9)
    return _save(fig, path)


def animate(res, path, *, every: int = 4, fps: int = 10, progress: bool | None = None,
            view: tuple[float, float] = (22.0, 11.0)) -> Path:
    """Write a GIF of the run (every ``every``-th step) to ``path``.

    The view (``view`` = width, height [m]) follows the team's centre, with labelled axes, the
    time and a legend of the marks.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter

    colors = _colors(res.p.shape[1])
    fig = _figure(figsize=(8, 5), layout="constrained")
    ax = fig.subplots()
    frames = list(range(0, len(res.t), every))
    fig.legend(handles=_legend_handles(res), fontsize=6, ncol=6, loc="outside lower center")

    def draw(k):
        ax.clear()
        _draw_state(ax, res, k, colors, trail_from=max(k - 60, 0))
        centre = res.p[k, :, :2].mean(axis=0)
        half = np.array(view) / 2
        _frame(ax, centre - half, centre + half)
        ax.set_title(f"{res.scenario.id}  t = {res.t[k]:.1f} s", fontsize=9)
        bar.update()

    path = Path(path)
    with Progress(len(frames), f"writing {path.name}", enabled=progress) as bar:
        FuncAnimation(fig, draw, frames=frames).save(path, writer=PillowWriter(fps=fps))
    return path


def compare(results: dict, path=None):
    """Runs of several policies on one scenario side by side.

    ``results`` maps a policy name to its :class:`~formation_env.SimulationResult`. Top: one
    phase-plane panel per policy (paths over the obstacle window, the formation and the
    obstacles at the moment of least clearance); bottom: RMS formation error against time.
    """
    names = list(results)
    cols = min(4, len(names))
    rows = int(np.ceil(len(names) / cols))
    fig = _figure(figsize=(4.2 * cols, 2.6 * rows + 2.6), layout="constrained")
    grid = fig.add_gridspec(rows + 1, cols)
    first = results[names[0]]
    colors = _colors(first.p.shape[1])
    ks = [k for _, k in key_moments(first)]
    win = slice(max(min(ks) - 20, 0), max(ks) + 1)
    # the window of the first run (the reference, as the suite orders them): a policy that
    # drives the team away runs off the panel rather than shrinking every other one
    pts = first.p[win, :, :2].reshape(-1, 2)
    lo, hi = pts.min(axis=0) - 2.0, pts.max(axis=0) + 2.0
    for n, name in enumerate(names):
        res = results[name]
        ax = fig.add_subplot(grid[n // cols, n % cols])
        k = _closest_step(res, win)
        _draw_state(ax, res, k, colors, trail_from=win.start)
        clear = res.metrics.get("min_obstacle_clearance", np.inf)
        ax.set_title(f"{name}\nt = {res.t[k]:.1f} s, min clearance {clear:.2f} m", fontsize=8)
        _frame(ax, (lo[0], min(lo[1], -3)), (hi[0], max(hi[1], 3)), fontsize=7)
        ax.tick_params(labelsize=7)
    fig.legend(handles=_legend_handles(first), fontsize=6, ncol=8, loc="outside upper center")
    ax = fig.add_subplot(grid[rows, :])
    f = first.scenario.formation
    for name, res in results.items():
        err = np.sqrt(np.mean(f.shape_error(res.p) ** 2, axis=1))
        ax.plot(res.t, np.maximum(err, 1e-4), lw=1.0, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("RMS formation error [m] (floor 1e-4)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=4)
    fig.suptitle(f"{first.scenario.id}: policies side by side (seed of the first episode)")
    return _save(fig, path)


def _closest_step(res, win: slice) -> int:
    """The step of least obstacle clearance within ``win`` (its middle without obstacles)."""
    if not res.obs_r.size:
        return (win.start + win.stop - 1) // 2
    d = np.linalg.norm(res.p[win, :, None] - res.obs_p[win, None], axis=-1) - res.obs_r
    d = np.where(res.obs_present[win, None], d, np.inf).min(axis=(1, 2))
    return win.start + int(np.argmin(d))


def summary_scatter(points: dict, path=None, *, title: str = ""):
    """One point per policy: mean minimum obstacle clearance against mean formation error.

    ``points`` maps a policy name to ``(x, x_half_width, y, y_half_width, contact_share)``;
    the half widths are drawn as error bars, the share of episodes with a contact as the
    marker's fill (white: none, red: all).
    """
    import matplotlib

    fig = _figure(figsize=(7.5, 5.0), layout="constrained")
    ax = fig.add_subplot()
    cmap = matplotlib.colormaps["Reds"]
    shown = {k: v for k, v in points.items() if v[0] <= 10.0}     # a team that flies apart is listed, not drawn
    off = [k for k in points if k not in shown]
    for n, (name, (x, dx, y, dy, share)) in enumerate(sorted(shown.items(), key=lambda kv: (kv[1][0], kv[1][2]))):
        ax.errorbar(x, y, xerr=dx, yerr=dy, fmt="o", ms=8, mfc=cmap(0.1 + 0.9 * share), mec="k",
                    ecolor="0.5", capsize=3)
        ax.annotate(name, (x, y), textcoords="offset points", xytext=(6, 4 if n % 2 == 0 else -11), fontsize=8)
    if off:
        ax.text(0.99, 0.01, "off the chart (formation RMS > 10 m): " + ", ".join(off), transform=ax.transAxes,
                ha="right", va="bottom", fontsize=7)
    ax.axhline(0.0, color="r", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set_xlabel("RMS formation error [m] (mean over episodes, 95% CI)")
    ax.set_ylabel("minimum obstacle clearance [m] (mean, 95% CI)")
    ax.set_title(title or "policies: safety against formation keeping (red fill: share of episodes with a contact)",
                 fontsize=9)
    ax.grid(alpha=0.3, which="both")
    return _save(fig, path)


def _save(fig, path):
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
    return fig
