"""Learning curves of training runs from their ``eval.csv`` (held-out seeds) as one PNG.

    python -m train.curves runs/ppo_joint runs/sac_joint ... --out docs/img/rl_learning_curves.png

x: team steps (transitions of a copy of the scenario; a ``shared`` run's vehicle samples are
divided by N). Left: the players' summed game cost per episode (log scale); middle, where
every run's ``eval.csv`` has ``wall_seconds``: the same against the run's wall time; right: the
share of held-out episodes with a contact. Dashed: the reference controller on the same seeds.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np


def read_run(folder) -> dict:
    folder = Path(folder)
    cfg = json.loads((folder / "config.json").read_text())
    with (folder / "eval.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    from formation_env import get_scenario

    per = get_scenario(cfg["scenario"]).formation.n_vehicles if cfg["mode"] == "shared" else 1
    return {"name": folder.name, "config": cfg,
            "steps": np.array([float(r["steps"]) for r in rows]) / per,
            "game_cost": np.array([float(r["game_cost"]) for r in rows]),
            "contact_share": np.array([float(r["contact_share"]) for r in rows]),
            # a deviate run's own cost J_i (None for the other modes)
            "deviator_cost": (np.array([float(r["deviator_cost"]) for r in rows])
                              if rows and "deviator_cost" in rows[0] else None),
            "wall_seconds": (np.array([float(r["wall_seconds"]) for r in rows])
                             if rows and "wall_seconds" in rows[0] else None),
            "reference": json.loads((folder / "reference.json").read_text())}


def plot(runs: list[dict], path, group=None) -> Path:
    """Learning curves of ``runs`` (:func:`read_run`'s) to ``path``.

    ``group(name) -> label``, if given, draws the runs of one label in one colour with one legend
    entry (many seeds of a few configurations); otherwise every run has its own colour and entry.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    timed = all(run["wall_seconds"] is not None for run in runs)
    fig = Figure(figsize=(17 if timed else 12, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3 if timed else 2)
    ax_cost, ax_contact = axes[0], axes[-1]
    labels = [group(run["name"]) if group else run["name"] for run in runs]
    colours = {lab: f"C{n}" for n, lab in enumerate(dict.fromkeys(labels))}
    for n, (run, lab) in enumerate(zip(runs, labels, strict=True)):
        color = colours[lab]
        first = labels.index(lab) == n                   # one legend entry per label
        ax_cost.plot(run["steps"], run["game_cost"], color=color, label=run["name"])
        ax_contact.plot(run["steps"], run["contact_share"], color=color, label=lab if first else None)
        ref = run["reference"]
        ax_cost.axhline(ref["game_cost"], color=color, ls="--", lw=0.8)
        if timed:
            axes[1].plot(run["wall_seconds"] / 60, run["game_cost"], color=color, label=run["name"])
            axes[1].axhline(ref["game_cost"], color=color, ls="--", lw=0.8)
    if timed:
        axes[1].set_yscale("log")
        axes[1].set_xlabel("wall time of the run [min] (evaluations included)")
        axes[1].set_ylabel("Σ J_i per episode (held-out seeds)")
        axes[1].grid(alpha=0.3)
    ax_cost.set_yscale("log")
    ax_cost.set_xlabel("team steps")
    ax_cost.set_ylabel("Σ J_i per episode (held-out seeds)")
    ax_cost.set_title("game cost; dashed: the reference on the same seeds", fontsize=9)
    ax_contact.set_xlabel("team steps")
    ax_contact.set_ylabel("share of episodes with a contact")
    ax_contact.set_ylim(-0.05, 1.05)
    ax_contact.axhline(runs[0]["reference"]["contact_share"], color="k", ls="--", lw=0.8, label="reference")
    for ax in (ax_cost, ax_contact):
        ax.grid(alpha=0.3)
    ax_contact.legend(fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.curves", description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run folders of train.run")
    ap.add_argument("--out", default="docs/img/rl_learning_curves.png")
    args = ap.parse_args(argv)
    print(plot([read_run(r) for r in args.runs], args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
