"""The tutorial of docs/tutorial.md as one script: a custom formation and scenario, registered,
trained on with stable-baselines3, and evaluated against the reference controller.

    bash scripts/setup.sh train baselines
    .venv/bin/python docs/tutorial_custom.py                 # ~6 min here (300 k training steps)
    TUTORIAL_STEPS=4096 .venv/bin/python docs/tutorial_custom.py   # a smoke run (the tests do this)

Everything it writes goes to ``runs/tutorial/`` (override with ``TUTORIAL_OUT``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

import formation_env as fe
from formation_env.suite import figures
from formation_env.suite.evaluate import evaluate

OUT = Path(os.environ.get("TUTORIAL_OUT", "runs/tutorial"))
STEPS = int(os.environ.get("TUTORIAL_STEPS", "300000"))
SEEDS = int(os.environ.get("TUTORIAL_SEEDS", "20"))

# 1. A formation: a diamond of five vehicles, the leader in front, 1.2 m apart. Offsets are
#    relative to the leader (its row is zero) and fixed in the world frame; the graph must be
#    connected. Edge weights are the lambda_k (running) and w_k (terminal) of the game.
diamond = fe.Formation(
    offsets=[[0.0, 0.0], [-1.2, 1.2], [-1.2, -1.2], [-2.4, 0.0], [-1.2, 0.0]],
    edges=[(0, 1), (0, 2), (1, 4), (2, 4), (1, 3), (2, 3), (0, 4)],
    name="diamond",
)
OUT.mkdir(parents=True, exist_ok=True)
figures.formation_graph(diamond, OUT / "diamond_graph.png")

# 2. A scenario: the leader's reference, the obstacles, the scoring. A moving obstacle crosses
#    the path; a static one sits ahead. init_noise makes every seed start a little differently.
scenario = fe.Scenario(
    id="Tutorial-Diamond-v0",
    formation=diamond,
    reference=fe.StraightLine(start=(0.0, 0.0), velocity=(1.0, 0.0)),
    obstacles=(fe.Obstacle(center=(12.0, 0.3), radius=0.6),
               fe.Obstacle(center=(20.0, -6.0), radius=0.4, velocity=(0.0, 0.3))),
    duration=30.0,
    init_noise=0.1,
    reference_policy="nash-nsb-all",
    description="a diamond of five past a static and a crossing obstacle (the tutorial's)",
)

# 3. Register it: the ID now works in gym.make, parallel_env, simulate and the suite of this process.
fe.register(scenario)
env = fe.parallel_env("Tutorial-Diamond-v0")
obs, infos = env.reset(seed=0)
print("agents:", env.agents, "observation size:", len(obs["vehicle_0"]))

# 4. The reference controller on it, with the figures an engineer looks at first.
res = fe.simulate(scenario, fe.make_policy("nash-nsb-all", scenario), seed=0)
print(f"reference: min obstacle clearance {res.metrics['min_obstacle_clearance']:.3f} m, "
      f"contacts {res.metrics['obstacle_collisions']}")
figures.phase_plane(res, OUT / "reference_phase_plane.png")
figures.clearances(res, OUT / "reference_clearances.png")

# 5. Train a residual PPO policy on it (a correction added to the reference's command).
from train.run import TrainConfig, train  # noqa: E402 - the train extra, only here

cfg = TrainConfig(scenario="Tutorial-Diamond-v0", algo="ppo", mode="residual", num_envs=8, total_steps=STEPS,
                  eval_every=max(STEPS // 4, 1), checkpoint_every=max(STEPS // 4, 1),
                  eval_seeds=list(range(10_000, 10_004)), algo_kwargs={"n_steps": 256, "batch_size": 512})
train(cfg, OUT / "ppo_residual", resume=(OUT / "ppo_residual" / "config.json").exists())

# 6. Evaluate it against the reference and the floors on the same seeds (paired): every episode
#    a row of episodes.jsonl, the comparison in summary.md, figures in figures/.
rows = evaluate(["nash-nsb-all", f"mine=sb3:{OUT / 'ppo_residual' / 'model.zip'}", "zero"],
                ["Tutorial-Diamond-v0"], list(range(1000, 1000 + SEEDS)), OUT / "eval")
for label in ("nash-nsb-all", "mine", "zero"):
    cost = np.mean([r["cost_total"] for r in rows if r["policy"] == label])
    free = np.mean([r["obstacle_collisions"] + r["vehicle_collisions"] == 0 for r in rows if r["policy"] == label])
    print(f"{label:<14} mean Σ J_i {cost:10.1f}   contact-free {100 * free:5.1f}%")
print("wrote", OUT)
