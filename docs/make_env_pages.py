"""Write one Markdown page per registered environment into docs/envs/ (Gymnasium's env-page style).

    python docs/make_env_pages.py            # rewrite the pages
    python docs/make_env_pages.py --figures  # and draw each page's picture (docs/envs/img/<ID>.png)
    python docs/make_env_pages.py --check    # fail if a page is out of date or its picture missing (the tests)

A page's picture is the phase plane of the scenario's reference controller over seed 0, at the
key moments of the run (first activation, closest approach, release, recovered).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import formation_env as fe
from formation_env.envs.observations import ObservationLayout

HERE = Path(__file__).parent / "envs"
IMG = HERE / "img"


def picture(sid: str) -> Path:
    """Draw the page's picture: the reference controller's run of seed 0."""
    from formation_env.suite import figures

    sc = fe.get_scenario(sid)
    res = fe.simulate(sc, fe.make_policy(sc.reference_policy, sc), seed=0)
    path = IMG / f"{sid}.png"
    figures.phase_plane(res, path)
    return path


def _obstacles(sc) -> str:
    if sc.random_obstacles is not None:
        ro = sc.random_obstacles
        return (f"{ro.count} per episode, drawn from the seed: each static, moving or appearing with equal chance, "
                f"radius {ro.radius[0]}–{ro.radius[1]} m, centre x {ro.x[0]}–{ro.x[1]} m, y {ro.y[0]}–{ro.y[1]} m, "
                f"speed {ro.speed[0]}–{ro.speed[1]} m/s, at least {ro.gap} m apart at all times.")
    if not sc.obstacles:
        return "none."
    rows = ["| kind | centre at t = 0 [m] | radius [m] | velocity [m/s] | appears at [s] |", "|---|---|---:|---|---:|"]
    for o in sc.obstacles:
        rows.append(f"| {o.kind} | ({o.center[0]:g}, {o.center[1]:g}) | {o.radius:g} | "
                    f"({o.velocity[0]:g}, {o.velocity[1]:g}) | {o.appear_time:g} |")
    return "\n\n" + "\n".join(rows)


def _reference(sc) -> str:
    ref = sc.reference
    if isinstance(ref, fe.StraightLine):
        return f"a straight line from {tuple(ref.start.tolist())} m at {tuple(ref.velocity.tolist())} m/s"
    return f"a `{type(ref).__name__}` reference"


def page(sid: str) -> str:
    sc = fe.get_scenario(sid)
    f = sc.formation
    N, m, K = f.n_vehicles, f.dim, sc.n_obstacle_slots
    opt = fe.EnvOptions()
    lay = ObservationLayout.from_options(f, opt)
    state_dim = fe.StateLayout(N, m, K).dim
    figs = f"thesis Figs. {sc.thesis_figures}" if sc.thesis_figures != "-" else "not a thesis figure"
    return f"""# {sid}

{sc.description} ({figs}.) Reference controller: `{sc.reference_policy}` (the scenario's
`reference_policy`, a name of the policy registry).

![{sid}: the reference controller over seed 0](img/{sid}.png)

*The reference controller over seed 0 (`python docs/make_env_pages.py --figures`).*

| | |
|---|---|
| agents (PettingZoo) | {N}: `vehicle_0` (leader) … `vehicle_{N - 1}` |
| action (per vehicle) | `Box(-{sc.u_max:g}, {sc.u_max:g}, ({m},), float32)`: acceleration [m/s²] |
| observation (per vehicle) | `Box(-inf, inf, ({lay.dim},), float32)` |
| state / Gymnasium observation | `Box(-inf, inf, ({state_dim},), float64)` |
| Gymnasium action | `Box(-{sc.u_max:g}, {sc.u_max:g}, ({N}, {m}), float32)` |
| step | dt = {sc.dt:g} s, exact zero-order hold of a double integrator |
| episode | {sc.n_steps} steps ({sc.duration:g} s) |
| import | `import formation_env; formation_env.parallel_env("{sid}")` or `gym.make("{sid}")` |

## Scenario

{N} vehicles in a `{f.name}` formation ({len(f.edges)} edges, all weights 1), the leader tracking
{_reference(sc)}; leader weights g = h = {sc.leader_weight:g}, R = {sc.control_weight:g}·I
(the reference controller's game horizon is its own setting: T = {fe.NASH_NSB_PRESETS["nash-nsb-all"].horizon:g} s in every preset). Vehicles are discs of radius {sc.vehicle_radius:g} m.
Initial positions: the slots{f" plus uniform noise in ±{sc.init_noise:g} m" if sc.init_noise else ""}.

Obstacles: {_obstacles(sc)}

## Usage

```python
import formation_env, gymnasium as gym

env = formation_env.parallel_env("{sid}")                 # PettingZoo, one agent per vehicle
obs, infos = env.reset(seed=0)
obs, rewards, terminations, truncations, infos = env.step(
    {{a: env.action_space(a).sample() for a in env.agents}})
u_ref = formation_env.make_policy("{sc.reference_policy}", env.scenario)(env.state())   # the reference

env = gym.make("{sid}", action_mode="residual")          # Gymnasium, joint control
envs = gym.make_vec("{sid}", num_envs=64, vectorization_mode="vector_entry_point")
```

## Observation

Per vehicle (PettingZoo), {lay.dim} float32 entries: own slot error, velocity and velocity
error ({3 * m}); for each of up to {lay.D} neighbours (graph order, zero-padded) the relative formation
error, relative velocity and a mask ({lay.D * (2 * m + 1)}); the {opt.k_obstacles} nearest present obstacles
whose surface is within {opt.sensing_range:g} m, nearest first (relative position, relative velocity,
radius, mask; {opt.k_obstacles * (2 * m + 2)}); the leader's tracking error ({2 * m}, zero for followers); an
is-leader flag. With `k_vehicles=k`, then the k nearest other vehicles within the sensing range
(relative position, relative velocity, mask; k·{2 * m + 1}), and with `agent_id=True` a one-hot
of the vehicle's index ({N}). Entry names: `env.observation_names`; definitions in
`formation_env/envs/observations.py`.

The global state (`env.state()`, and the Gymnasium observation), {state_dim} float64 entries:
`z` ({2 * N * m}, `[p_0, v_0, p_1, v_1, ...]`), `z_d` ({2 * N * m}), `a_ref` ({m}), {K} obstacle slot(s) of
position, velocity, radius, present ({K * (2 * m + 2)}), `t` (1). Names: `env.state_names`.

## Reward

Each vehicle's own running cost of the game, negated, over the step, minus a penalty while in contact:

    r_i = -dt (e^T G_i e + u_i^T R_ii u_i) - collision_penalty · [vehicle i touches an obstacle or a vehicle]

with e = z − z_d before the step, G_i player i's weight (its incident edges, and for the leader the
tracking term g·I), u_i the applied acceleration, contact judged after the step. Gymnasium's
reward is the sum over vehicles (the per-vehicle rewards are in `info["vehicle_rewards"]`).

## Episode end

* Truncation after {sc.n_steps} steps (`max_episode_steps`).
* Termination only with `terminate_on_collision=True`, when a vehicle touches an obstacle or
  another vehicle; the whole team ends.
* Vector env: next-step autoreset by default; `autoreset_mode="SameStep"` (the ending step
  restarts the sub-env, its last observation in `info["final_obs"]`) or `"Disabled"`
  (`reset(options={{"reset_mask": mask}})` restarts the masked rows; TorchRL's mode); the mode in
  `metadata["autoreset_mode"]`.

## Infos

Per vehicle: `reference_action` (the reference controller's action for the state returned)
and `reference_safety_active` (whether its safety layer changed that action), with
`reference_info=True`, a named `reference`, or `action_mode="residual"`; `cost_formation`, `cost_tracking`, `cost_control` (the step's terms, × dt),
`obstacle_clearance`, `vehicle_clearance` (surface to surface, inf when nothing is there),
`obstacle_contact`, `vehicle_contact`, `slot_error`, `applied_action`. The PettingZoo env gives
plain Python values (floats, bools, lists for vectors); the Gymnasium and vector envs give arrays.

## Arguments

| argument | default | meaning |
|---|---|---|
| `render_mode` | `None` | `"rgb_array"` (frames as uint8 arrays) or `"human"` (a matplotlib window) |
| `action_mode` (Gymnasium, vector) | `"absolute"` | `"residual"`: the action is added to the reference controller's command, the sum limited to ±u_max |
| `terminate_on_collision` | `{opt.terminate_on_collision}` | see Episode end |
| `collision_penalty` | `{opt.collision_penalty:g}` | per step in contact |
| `k_obstacles` | `{opt.k_obstacles}` | obstacle slots per local observation |
| `sensing_range` | `{opt.sensing_range:g}` | [m], surface distance (centre distance for vehicles) |
| `k_vehicles` | `{opt.k_vehicles}` | nearest-vehicle slots per local observation |
| `agent_id` | `{opt.agent_id}` | a one-hot of the vehicle's index in each local observation |
| `reference_info` | `{opt.reference_info}` | compute the reference action for the infos (one controller call per step); `None`: only when `reference` or `reference_avoid` is given |
| `reference` | `None` | the reference controller: a `formation_env.Policy` built for the scenario, a policy spec (`"nash-cbf"`), or `None` for `{sc.reference_policy}` |
| `reference_avoid` | `None` | shorthand for `reference=NashNSBBCPolicy(scenario, avoid=...)` (`"all"`, `"leader"`, `"none"`) |
| `max_episode_steps` | `{sc.n_steps}` | truncation length |
| `blas_threads` | `{opt.blas_threads}` | BLAS threads a step of 64 rows or more may use; `None`: as BLAS is set (`formation_env/threads.py`) |
| `kernel_threads` | `{opt.kernel_threads}` | threads a step of 512 rows or more splits its compiled kernels across (the infos' reference too); `None`: every CPU the process may use; the same bits whatever the number (`formation_env/threads.py`) |

Unknown arguments raise `formation_env.ArgumentTypeError` (a `TypeError`) naming the accepted ones; `reset(options=...)` takes no options but the
vector env's `reset_mask` with `autoreset_mode="Disabled"` (the Gymnasium and vector envs refuse any other, the PettingZoo env warns). To change the scenario itself, pass a Scenario:
`formation_env.parallel_env(formation_env.get_scenario("{sid}", u_max=5.0))`.

## Version history

* v0: first release. Release 0.2 renamed the info `nsb_active` to `reference_safety_active`
  and added the `reference` argument; the dynamics, rewards and observations are unchanged.
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--figures", action="store_true", help="draw the pictures too (a run per scenario)")
    args = ap.parse_args()
    HERE.mkdir(exist_ok=True)
    stale = []
    for sid in fe.scenarios.BUILTIN_SCENARIOS:
        path, text = HERE / f"{sid}.md", page(sid)
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(path.name)
            if not (IMG / f"{sid}.png").exists():
                stale.append(f"img/{sid}.png")
        else:
            path.write_text(text)
            if args.figures:
                print("drew", picture(sid))
    index = "# Environments\n\n" + "\n".join(f"* [{sid}]({sid}.md): {fe.get_scenario(sid).description}"
                                              for sid in fe.scenarios.BUILTIN_SCENARIOS) + "\n"
    if args.check:
        if not (HERE / "README.md").exists() or (HERE / "README.md").read_text() != index:
            stale.append("README.md")
        if stale:
            print("out of date (run python docs/make_env_pages.py):", ", ".join(stale))
            return 1
        return 0
    (HERE / "README.md").write_text(index)
    return 0


if __name__ == "__main__":
    sys.exit(main())
