"""Thesis-style figures of a recorded run (matplotlib, imported lazily, works headless).

* :func:`phase_plane`: paths, formation snapshots and obstacles (thesis Figs. 7.2, 7.9 ...);
  several panels (A, B, C, D) at successive times when an obstacle moves or appears.
* :func:`position_errors`: X and Y position errors ``p_i - p_d,i`` per vehicle (Figs. 7.3/7.4).
* :func:`leader_controls`: the leader's command, its Nash part, and when NSB is in charge
  (Figs. 7.12, 7.16 ...).
* :func:`animate`: a GIF of the run.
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


def _snapshot_steps(res, count: int) -> np.ndarray:
    """Steps spread over the part of the run where obstacles matter (else over the run)."""
    S = len(res.t) - 1
    if res.obs_r.size:
        d = np.linalg.norm(res.p[:, :, None] - res.obs_p[:, None], axis=-1) - res.obs_r
        near = np.flatnonzero((np.where(res.obs_present[:, None], d, np.inf) < 4.0).any(axis=(1, 2)))
        if near.size:
            lo, hi = max(near[0] - 20, 0), min(near[-1] + 20, S)
            return np.linspace(lo, hi, count).round().astype(int)
    return np.linspace(0, S, count).round().astype(int)


def _draw_state(ax, res, k: int, colors, *, trail_from: int = 0, labels: bool = False) -> None:
    _, _, Circle = _mpl()
    sc = res.scenario
    f = sc.formation
    for i in range(f.n_vehicles):
        ax.plot(res.p[trail_from:k + 1, i, 0], res.p[trail_from:k + 1, i, 1], lw=0.9,
                color=colors[i], label=f"vehicle {i}" + (" (leader)" if i == f.leader else "")
                if labels else None)
    for a, b in f.edges:
        ax.plot(res.p[k, [a, b], 0], res.p[k, [a, b], 1], color="0.55", lw=0.6, zorder=2)
    ax.scatter(res.p[k, :, 0], res.p[k, :, 1], c=colors, s=18, zorder=3, edgecolors="k", linewidths=0.4)
    ax.scatter(res.p_d[k, :, 0], res.p_d[k, :, 1], marker="x", c="0.4", s=12, zorder=2, linewidths=0.7)
    for j in range(res.obs_r.size):
        if not res.obs_present[k, j]:
            continue
        c = res.obs_p[k, j, :2]
        ax.add_patch(Circle(c, res.obs_r[j], color="0.25", alpha=0.55, zorder=1))
        if res.safety_radius is not None:
            ax.add_patch(Circle(c, res.safety_radius[j], fill=False, ls="--", lw=0.7, color="0.25", zorder=1))


def phase_plane(res, path=None, *, panels: int | None = None):
    """Phase plane (x-y) of a run; returns the figure and saves it if ``path`` is given.

    Dashed circles are the safety circles the run's policy keeps (``res.safety_radius``); crosses are the
    desired (nominal) slots at the snapshot time.
    """
    colors = _colors(res.p.shape[1])
    dynamic = bool(res.obs_r.size) and (np.ptp(res.obs_p, axis=0).max() > 0
                                        or not res.obs_present.all())
    panels = panels or (4 if dynamic else 1)
    cols = 2 if panels > 1 else 1
    rows = int(np.ceil(panels / cols))
    size = (6.5 * cols, 3.6 * rows) if panels > 1 else (11.0, 3.8)
    fig = _figure(figsize=size, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    steps = _snapshot_steps(res, panels if panels > 1 else 5)
    if panels > 1:  # zoom on the window the snapshots cover
        win = slice(steps[0], steps[-1] + 1)
        pts = [res.p[win, :, :2].reshape(-1, 2)]
        if res.obs_r.size:
            seen = res.obs_present[win]
            pts.append(res.obs_p[win, :, :2][seen] + res.obs_r[np.nonzero(seen)[1], None])
            pts.append(res.obs_p[win, :, :2][seen] - res.obs_r[np.nonzero(seen)[1], None])
        pts = np.vstack(pts)
    else:
        pts = np.vstack([res.p[..., :2].reshape(-1, 2), res.p_d[..., :2].reshape(-1, 2)])
    lo, hi = pts.min(axis=0) - 1.5, pts.max(axis=0) + 1.5
    for n, ax in enumerate(axes[:panels]):
        if panels == 1:
            for k in steps:
                _draw_state(ax, res, k, colors, trail_from=k)
            _draw_state(ax, res, len(res.t) - 1, colors, labels=True)
            ax.set_title(f"{res.scenario.id}: phase plane")
        else:
            k = steps[n]
            _draw_state(ax, res, k, colors, labels=(n == 0))
            ax.set_title(f"({'ABCDEFGH'[n % 8]}) t = {res.t[k]:.1f} s")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(min(lo[1], -4), max(hi[1], 4))
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(alpha=0.3)
    for ax in axes[panels:]:
        ax.set_visible(False)
    fig.legend(*axes[0].get_legend_handles_labels(), fontsize=7, ncol=5, loc="outside lower center")
    if panels > 1:
        fig.suptitle(f"{res.scenario.id}: phase plane")
    return _save(fig, path)


def position_errors(res, path=None):
    """X and Y position errors of every vehicle against time."""
    colors = _colors(res.p.shape[1])
    err = res.p - res.p_d
    m = err.shape[2]
    fig = _figure(figsize=(7.5, 2.6 * m), layout="constrained")
    axes = fig.subplots(m, 1, sharex=True, squeeze=False).ravel()
    for a, ax in enumerate(axes):
        for i in range(err.shape[1]):
            ax.plot(res.t, err[:, i, a], color=colors[i], lw=0.9, label=f"{i}")
        ax.set_ylabel(f"{'XYZ'[a]} error [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(title="vehicle", fontsize=6, ncol=5)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{res.scenario.id}: position errors p_i - p_d,i")
    return _save(fig, path)


def leader_controls(res, path=None):
    """The leader's commanded acceleration and its Nash part; shaded where NSB is in charge."""
    ld = res.scenario.formation.leader
    t = res.t[:-1]
    m = res.u.shape[2]
    active = res.safety_active[:, ld]
    fig = _figure(figsize=(7.5, 2.2 * (m + 1)), layout="constrained")
    axes = fig.subplots(m + 1, 1, sharex=True).ravel()
    for a in range(m):
        ax = axes[a]
        ax.plot(t, res.u_nominal[:, ld, a], lw=0.9, ls="--", label="Nash (receding horizon)")
        ax.plot(t, res.u[:, ld, a], lw=1.1, label="applied (Nash + NSB)")
        ax.fill_between(t, 0, 1, where=active, transform=ax.get_xaxis_transform(), color="tab:red",
                        alpha=0.15, lw=0, label="NSB in charge")
        ax.set_ylabel(f"u_{'xyz'[a]} [m/s²]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[m].step(t, active.astype(int), where="post", color="tab:red")
    axes[m].set_yticks([0, 1], ["Nash formation", "NSB obstacle"])
    axes[m].set_ylim(-0.3, 1.3)
    axes[m].set_ylabel("task in charge")
    axes[m].grid(alpha=0.3)
    axes[m].set_xlabel("t [s]")
    fig.suptitle(f"{res.scenario.id}: control signals of the leader (vehicle {ld})")
    return _save(fig, path)


def animate(res, path, *, every: int = 4, fps: int = 10, progress: bool = True) -> Path:
    """Write a GIF of the run (every ``every``-th step) to ``path``."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    colors = _colors(res.p.shape[1])
    fig = _figure(figsize=(8, 4), layout="constrained")
    ax = fig.subplots()
    frames = list(range(0, len(res.t), every))
    lo = res.p[..., :2].min(axis=(0, 1)) - 1
    hi = res.p[..., :2].max(axis=(0, 1)) + 1

    def draw(k):
        ax.clear()
        _draw_state(ax, res, k, colors, trail_from=max(k - 60, 0))
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(min(lo[1], -4), max(hi[1], 4))
        ax.set_aspect("equal", adjustable="box")
        ax.set_title(f"{res.scenario.id}  t = {res.t[k]:.1f} s")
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
    steps = _snapshot_steps(first, 2)
    win = slice(steps[0], steps[-1] + 1)
    # the window of the first run (the reference, as the suite orders them): a policy that
    # drives the team away runs off the panel rather than shrinking every other one
    pts = first.p[win, :, :2].reshape(-1, 2)
    lo, hi = pts.min(axis=0) - 2.0, pts.max(axis=0) + 2.0
    for n, name in enumerate(names):
        res = results[name]
        ax = fig.add_subplot(grid[n // cols, n % cols])
        k = _closest_step(res, win)
        _draw_state(ax, res, k, colors, trail_from=steps[0])
        clear = res.metrics.get("min_obstacle_clearance", np.inf)
        ax.set_title(f"{name}\nt = {res.t[k]:.1f} s, min clearance {clear:.2f} m", fontsize=8)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(min(lo[1], -3), max(hi[1], 3))
        ax.set_aspect("equal", adjustable="box")
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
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
