"""Where the from-scratch PPO policies lose to Nash on Formation-Free-v0: the episode over time.

    .venv/bin/python scripts/free_profile.py [--seeds 20] [--out docs/rl/free_profile.md]

On the held-out seeds of ``scripts/free_sanity.py`` (20,000 and up), the reference (the Nash
command: nothing to avoid on Free), the behaviour-cloned run (``ppo_free_bc_s0``) and the
finished from-scratch seeds of ``ppo_free_kl.json``, ``ppo_free_kl_raw.json`` and
``ppo_free_kl_raw_std1_lam99.json`` and its runs continued to 60 M samples
(``ppo_free_kl_raw_std1_lam99_60m.json``), ``ppo_free_kl_raw_std1_lam99_ep50.json`` and
``ppo_free_kl_raw_std1_lam99_ep50_lin.json`` (``docs/rl/runs/<config>_s<k>``), each episode
recorded by ``formation_env.simulate_batch``. Per time step, averaged over vehicles and seeds:
the formation error ``|p_i - p_d,i|`` and the command's size ``|u_i|``; the table gives them at
a few times, the figure (``docs/img/rl_free_profile.png``) at every step.

Then the question whether the policy class can hold the answer at all, without a hidden layer:
the least-squares linear map (with a bias) from the shared local observation to the reference's
action, fitted on 200,000 vehicle samples of the reference's own rollouts on the training
seeds (``train.bc.collect``), then run on the same held-out seeds through the training adapter
(``train.held_out.team_episodes``), against the reference and the zero floor there.

Last, whether the from-scratch policies are timid: each finished seed's command multiplied by a
gain (``GAINS``; clipped at the actuator bound) on the same seeds. If a louder copy of a policy
is cheaper, PPO stopped short along a direction it could have followed.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

import formation_env as fe

RUNS = Path("docs/rl/runs")
SCENARIO = "Formation-Free-v0"
FIRST_SEED = 20_000
FIGURE = Path("docs/img/rl_free_profile.png")
TIMES = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 39.9)
GAINS = (1.0, 1.5, 2.0, 3.0, 5.0)


class _Louder(fe.Policy):
    """``policy`` (already loaded) with its command multiplied by ``gain`` (at most ``u_max``)."""

    def __init__(self, policy, gain: float) -> None:
        super().__init__(policy.scenario)
        self.policy, self.gain = policy, gain

    def reset(self) -> None:
        self.policy.reset()

    def _act(self, states):
        step = self.policy._act(states)
        lim = self.scenario.u_max
        u = np.clip(self.gain * step.u, -lim, lim)
        return dataclasses.replace(step, u=u, u_nominal=u, saturated=np.abs(u).max(axis=-1) >= lim)


def _profile(policies, seeds) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Time (T,), mean formation error (T,), mean command size (T,) and mean Σ J_i."""
    res = fe.simulate_batch(SCENARIO, policies, seeds)
    err = np.mean([np.linalg.norm(r.p - r.p_d, axis=-1).mean(axis=-1) for r in res], axis=0)
    u = np.mean([np.linalg.norm(r.u, axis=-1).mean(axis=-1) for r in res], axis=0)
    return res[0].t, err, u, float(np.mean([r.player_costs.sum() for r in res]))


def _linear_fit(seeds: list[int], samples: int) -> dict:
    from train import action_units
    from train.adapters import FormationSB3VecEnv
    from train.bc import collect
    from train.held_out import reference_score, team_episodes

    scale = action_units.resolve("reference", SCENARIO, 0)
    demo = FormationSB3VecEnv(SCENARIO, 16, mode="shared", action_scale=scale, reference_info=True, seed=0)
    obs, act = collect(demo, samples, progress=False)
    X = np.hstack([obs, np.ones((len(obs), 1))]).astype(float)
    W, *_ = np.linalg.lstsq(X, act.astype(float), rcond=None)
    rms = float(np.sqrt(np.mean((act - X @ W) ** 2)))
    held = FormationSB3VecEnv(SCENARIO, len(seeds), mode="shared", action_scale=scale, seed=0, reset_seeds=seeds)

    def linear(o):
        return (np.hstack([o, np.ones((len(o), 1))]) @ W).astype(np.float32)

    return {"samples": len(obs), "inputs": obs.shape[1], "residual_rms": rms,
            "action_rms": float(np.sqrt(np.mean(act.astype(float) ** 2))),
            "linear": team_episodes(held, linear)["game_cost"], "reference": reference_score(held)["game_cost"],
            "zero": team_episodes(held, lambda o: np.zeros((len(o), 2), np.float32))["game_cost"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--out", default="docs/rl/free_profile.md")
    args = ap.parse_args()
    if args.seeds < 1:
        ap.error(f"--seeds must be at least 1, got {args.seeds}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from train.files import write_atomic
    from train.policies import TrainedPolicy

    sc = fe.get_scenario(SCENARIO)
    seeds = list(range(FIRST_SEED, FIRST_SEED + args.seeds))
    rows = {"reference (Nash)": [fe.make_policy(sc.reference_policy, sc) for _ in seeds],
            "BC + PPO (`ppo_free_bc_s0`)": [TrainedPolicy(sc, RUNS / "ppo_free_bc_s0" / "model.zip") for _ in seeds]}
    for config in ("ppo_free_kl", "ppo_free_kl_raw", "ppo_free_kl_raw_std1_lam99", "ppo_free_kl_raw_std1_lam99_60m",
                   "ppo_free_kl_raw_std1_lam99_ep50", "ppo_free_kl_raw_std1_lam99_ep50_lin"):
        for k in range(5):
            run = RUNS / f"{config}_s{k}"
            if (run / "meta.json").exists():                  # a finished run
                rows[f"from scratch (`{run.name}`)"] = [TrainedPolicy(sc, run / "model.zip") for _ in seeds]
    prof = {name: _profile(pols, seeds) for name, pols in rows.items()}
    t = prof["reference (Nash)"][0]
    at = [int(np.argmin(np.abs(t - x))) for x in TIMES]
    head = "| policy | Σ J_i (mean) | " + " | ".join(f"t = {t[i]:.1f} s" for i in at) + " |"
    rule = "|---|---:|" + "---:|" * len(at)
    lines = [f"`{SCENARIO}`, {args.seeds} held-out seeds ({seeds[0]}–{seeds[-1]}); made with "
             f"`.venv/bin/python scripts/free_profile.py`. Means over vehicles and seeds.", "",
             "Formation error |p_i − p_d,i| [m]:", "", head, rule]
    lines += [f"| {n} | {c:.4g} | " + " | ".join(f"{e[i]:.3g}" for i in at) + " |" for n, (_, e, _, c) in prof.items()]
    lines += ["", "Command size |u_i| [m/s²]:", "", head, rule]
    lines += [f"| {n} | {c:.4g} | " + " | ".join(f"{u[i]:.3g}" for i in at) + " |" for n, (_, _, u, c) in prof.items()]
    fit = _linear_fit(seeds, 200_000)
    lines += ["", f"A linear policy (least squares on {fit['samples']:,} vehicle samples of the reference, "
              f"{fit['inputs']} inputs and a bias; residual RMS {fit['residual_rms']:.3g} against the actions' "
              f"{fit['action_rms']:.3g}, in action units) on the same seeds through the training adapter:", "",
              "| policy | Σ J_i (mean) | / reference's |", "|---|---:|---:|"]
    for name in ("reference", "linear", "zero"):
        lines.append(f"| {name} | {fit[name]:.4g} | {fit[name] / fit['reference']:.4g} |")
    nash = prof["reference (Nash)"][3]
    lines += ["", "Each from-scratch seed with its command multiplied by a gain (Σ J_i / the reference's, "
              "same seeds), and the exploration noise it ended with (the Gaussian's σ per action component, "
              "in action units, from its `model.zip`):", "",
              "| policy | σ at the end | " + " | ".join(f"× {g:g}" for g in GAINS) + " |",
              "|---|---:|" + "---:|" * len(GAINS)]
    for name in [n for n in rows if n.startswith("from scratch")]:
        sigma = float(np.exp(rows[name][0].model.policy.log_std.detach().numpy()).mean())
        # the seeds' loaded policies, each wrapped: no model is read from disk again
        ratios = [_profile([_Louder(p, g) for p in rows[name]], seeds)[3] / nash for g in GAINS]
        lines.append(f"| {name} | {sigma:.3g} | " + " | ".join(f"{r:.3g}" for r in ratios) + " |")
    text = "\n".join(lines) + "\n"
    write_atomic(Path(args.out), text)

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for name, (tt, e, u, _) in prof.items():
        style = (dict(lw=2.2, color="k") if name.startswith("reference")      # dashed: no VecNormalize,
                 else dict(lw=1.1, ls=":") if "_raw_std1_" in name                 # dotted: log_std -1, GAE 0.99 too
                 else dict(lw=1.1, ls="--") if "_raw_" in name else dict(lw=1.1))
        ax[0].semilogy(tt, np.maximum(e, 1e-12), label=name, **style)
        ax[1].semilogy(tt[:len(u)], np.maximum(u, 1e-12), label=name, **style)   # one command per step
    ax[0].set(xlabel="t [s]", ylabel="formation error [m]", title="mean |p_i − p_d,i|")
    ax[1].set(xlabel="t [s]", ylabel="|u| [m/s²]", title="mean command size")
    ax[0].set_ylim(1e-6, 1)
    ax[1].set_ylim(1e-6, 10)
    ax[1].legend(fontsize=7)
    fig.suptitle(f"{SCENARIO}: Nash against PPO, {args.seeds} held-out seeds")
    fig.tight_layout()
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=110)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
