"""Rendering of environment frames (matplotlib, imported lazily; works headless).

Shows vehicles, their desired slots, the graph edges, obstacles and their safety circles,
in a window that follows the formation's reference. Only constructed when an environment
has a ``render_mode``: nothing is drawn or allocated otherwise.
"""

from __future__ import annotations

import os
import sys
import warnings

import numpy as np

from ..errors import InvalidArgumentError

RENDER_MODES = ("human", "rgb_array")


class Renderer:
    """Draws frames of one row of a :class:`~formation_env.sim.core.BatchCore`.

    Parameters
    ----------
    scenario : Scenario
    mode : {"human", "rgb_array"}
    fps : float
        Frames per second of "human" mode.
    safety_radius : callable or None
        ``safety_radius(obs_r) -> radii or None``: the dashed safety circles (those of the
        environment's reference controller, :meth:`Policy.safety_radius`).
    """

    def __init__(self, scenario, mode: str, fps: float, safety_radius=None,
                 size: tuple[int, int] = (640, 360)) -> None:
        if mode not in RENDER_MODES:
            raise InvalidArgumentError(f"render_mode must be one of {RENDER_MODES} or None, got {mode!r}")
        try:
            import matplotlib
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure
        except ImportError as exc:  # pragma: no cover - matplotlib is a runtime dependency
            raise ImportError("rendering needs matplotlib: pip install matplotlib") from exc
        self.scenario, self.mode, self.fps, self.safety_radius = scenario, mode, fps, safety_radius
        self._cmap = matplotlib.colormaps["tab10"]
        dpi = 80
        #: "human" mode without a screen: nothing is drawn (a warning said so once)
        self.headless = mode == "human" and not has_display()
        if self.headless:
            warnings.warn("render_mode='human' has no display here (matplotlib backend "
                          f"{matplotlib.get_backend()!r}): nothing is shown and frames are not drawn. "
                          "Use render_mode='rgb_array' for frames, or run where a display is.", UserWarning,
                          stacklevel=4)
        if mode == "human" and not self.headless:
            import matplotlib.pyplot as plt

            self._plt = plt
            self.fig = plt.figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
        else:
            self.fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.06, 0.08, 0.92, 0.86))

    def draw(self, p, p_d, obs_p, obs_r, present, t: float):
        """Draw one frame: ``p, p_d`` (N, m), ``obs_p`` (K, m), ``obs_r, present`` (K,)."""
        from matplotlib.patches import Circle

        if self.headless:
            return None
        ax = self.ax
        ax.clear()
        f = self.scenario.formation
        for a, b in f.edges:
            ax.plot(p[[a, b], 0], p[[a, b], 1], color="0.6", lw=0.8, zorder=2)
        ax.scatter(p_d[:, 0], p_d[:, 1], marker="x", c="0.45", s=14, zorder=2)
        colors = [self._cmap(i % 10) for i in range(len(p))]
        ax.scatter(p[:, 0], p[:, 1], c=colors, s=30, edgecolors="k", linewidths=0.5, zorder=3)
        d = self.safety_radius(obs_r) if self.safety_radius is not None else None
        for k, (c, r, here) in enumerate(zip(obs_p, obs_r, present, strict=True)):
            if here:
                ax.add_patch(Circle(c[:2], r, color="0.3", alpha=0.6, zorder=1))
                if d is not None:
                    ax.add_patch(Circle(c[:2], d[k], fill=False, ls="--", lw=0.8, color="0.3"))
        cx, cy = p_d[f.leader, 0], p_d[f.leader, 1]
        ax.set_xlim(cx - 14, cx + 6)
        ax.set_ylim(cy - 5.6, cy + 5.6)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
        ax.set_title(f"{self.scenario.id}  t = {t:.1f} s", fontsize=9)
        if self.mode == "human":
            self.fig.canvas.draw_idle()
            self._plt.pause(1.0 / self.fps)
            return None
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        if self.mode == "human" and not self.headless:
            self._plt.close(self.fig)


#: matplotlib backends that draw to no screen
NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template", "module://matplotlib_inline.backend_inline"}


def has_display() -> bool:
    """Whether matplotlib can show a window here: an interactive backend (and, on Linux, a display)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    import matplotlib
    import matplotlib.pyplot  # noqa: F401 - resolves the backend matplotlib would use

    return matplotlib.get_backend().lower() not in NON_INTERACTIVE


class LazyRenderer:
    """What every front end holds: a :class:`Renderer` of its :class:`Episodes`, made on the first frame.

    The safety circles are those of the episodes' reference controller
    (:meth:`Episodes.safety_radius`).
    """

    def __init__(self, episodes, mode: str | None, fps: float) -> None:
        if mode is not None and mode not in RENDER_MODES:
            raise InvalidArgumentError(f"render_mode must be one of {RENDER_MODES} or None, got {mode!r}")
        self.episodes, self.mode, self.fps = episodes, mode, fps
        self._renderer: Renderer | None = None

    def frame(self, row: int = 0):
        """Draw row ``row``; None without a render mode (and in "human" mode)."""
        if self.mode is None:
            return None
        ep = self.episodes
        if self._renderer is None:
            self._renderer = Renderer(ep.scenario, self.mode, self.fps, ep.safety_radius)
        core = ep.core
        op, _, pres = core.obstacles()
        return self._renderer.draw(core.p[row], core.desired()[0][row], op[row], core.obs_radius[row],
                                   pres[row], float(core.t[row]))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
