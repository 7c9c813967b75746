"""Environment steps per second of formation_env against its peers, measured side by side.

    python benchmarks/throughput.py [--repeats 9] [--seconds 0.5] [--sizes 1 64 1024 4096] [--json FILE]

Cases, all with 10 agents, interleaved and repeated (medians reported):

* formation_env PettingZoo env (one env) and vector env at each B, with random actions and
  with the reference controller computing every action (``Formation-MovingObstacle-v0``,
  one moving obstacle), with the options a user gets by default (``reference_info`` off
  unless asked for, so the reference runs once, in the loop); and at the largest B, random
  actions with ``reference_info=True`` (the reference's action computed for the infos), and
  the reference loop timed over whole episodes, one per call (:func:`fe_vector_episodes`);
* whole episodes one at a time: ``formation_env.simulate`` with the reference (and with zero
  actions) against navground's C++ ``world.run`` of the same team with ORCA and the moving
  obstacle (:func:`navground_world`), 400 steps of 0.1 s each; ``simulate`` runs as users get
  it, the whole episode in the compiled kernel (:mod:`formation_env.compiled`, compiled once
  before timing), metrics computed from the recorded arrays;
* MPE2 ``simple_spread_v3`` and ``simple_formation_v1`` (N = 10, continuous actions), one env;
* VMAS ``navigation`` (n_agents = 10) on the CPU at each B;
* JaxMARL's MPE ``simple_spread`` (10 agents, continuous actions) at each B: a jitted vmapped
  step per call, and a jitted ``lax.scan`` of 100 vmapped steps per call (its compile time
  excluded from the rate and reported apart);
* a plain numpy floor at the largest B: 10 double integrators per copy, a gain matmul and
  obstacle distances, nothing else.

Random actions are drawn before timing and cycled, so the sampler's speed is not measured.
Each case is timed next to the peers it is compared to, in an order that flips every repeat;
a ratio is the median over repeats of the two rates measured in the same repeat (the speed of
this kind of machine drifts by up to 2x over tens of seconds, which a ratio of medians taken
far apart in time does not cancel).
Needs the ``bench`` extra (vmas, mpe2, jaxmarl, navground) for the peers; missing peers are
skipped. The BLAS pools and their threads are reported (threadpoolctl): formation_env runs with
BLAS as loaded (its ``blas_threads`` options unset) and its compiled kernels on every usable CPU
(``kernel_threads`` unset; the number is reported), JaxMARL with XLA's own pool.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
import tracemalloc
import warnings

import numpy as np

ID = "Formation-MovingObstacle-v0"
N = 10
POOL = 16  # pre-drawn random actions, cycled


def _timed(step, seconds: float) -> float:
    """Env steps per second of ``step()`` (which returns how many env steps it made).

    Three warm-up calls first, or ``step.warmup`` (a whole-episode stepper warms up once, when
    it is made: a call is a whole episode).
    """
    for _ in range(getattr(step, "warmup", 3)):
        step()
    done, t0 = 0, time.perf_counter()
    while True:
        done += step()
        el = time.perf_counter() - t0
        if el >= seconds:
            return done / el


# ---------------------------------------------------------------- formation_env cases
def fe_parallel(reference: bool):
    import formation_env as fe

    env = fe.parallel_env(ID)                                  # the defaults a user gets
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.possible_agents} for _ in range(POOL)]
    policy = fe.NashNSBBCPolicy(env.scenario) if reference else None
    names = env.possible_agents
    idx = [int(a.split("_")[1]) for a in names]
    k = [0]

    def step():
        if not env.agents:
            env.reset()
        if policy is None:
            k[0] = (k[0] + 1) % POOL
            env.step(pool[k[0]])
        else:
            u = policy(env.state())
            env.step({a: u[i] for a, i in zip(names, idx, strict=True)})
        return 1

    return step


def fe_vector(B: int, reference: bool, reference_info: bool | None = None):
    import gymnasium as gym

    import formation_env as fe

    envs = gym.make_vec(ID, num_envs=B, vectorization_mode="vector_entry_point", reference_info=reference_info)
    obs, _ = envs.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (B, N, 2)).astype(np.float32) for _ in range(POOL)]
    policy = fe.NashNSBBCPolicy(fe.get_scenario(ID)) if reference else None
    box, k = [obs], [0]

    def step():
        if policy is None:
            k[0] = (k[0] + 1) % POOL
            envs.step(pool[k[0]])
        else:
            box[0] = envs.step(policy(box[0]))[0]
        return B

    return step


def fe_vector_episodes(B: int):
    """The reference loop of :func:`fe_vector` a whole episode per call (reset, then every step to
    its end): every phase of the episode weighs what it weighs in a run. In the windowed case the
    batch's copies meet the obstacle together, so a window lands in one phase (a step at the
    encounter costs about three times one with no task near)."""
    import gymnasium as gym

    import formation_env as fe

    envs = gym.make_vec(ID, num_envs=B, vectorization_mode="vector_entry_point")
    scenario = fe.get_scenario(ID)
    policy, steps = fe.NashNSBBCPolicy(scenario), scenario.n_steps
    seed = [0]

    def step():
        obs, _ = envs.reset(seed=seed[0])
        seed[0] += 1
        for _ in range(steps):
            obs = envs.step(policy(obs))[0]
        return B * steps

    envs.step(policy(envs.reset(seed=10**6)[0]))            # load the kernels before timing
    step.warmup = 0
    return step


def numpy_floor(B: int):
    """The least a batched double-integrator step with a gain and obstacle distances costs."""
    import formation_env as fe

    K3 = fe.FormationGame(fe.triangle(4), 10.0).solve().gain_axis.reshape(N, N, 2)
    p, v = np.zeros((B, N, 2)), np.ones((B, N, 2))
    off = fe.triangle(4).offsets
    obs = np.array([[15.0, 0.3]])
    dt = 0.1

    def step():
        nonlocal p, v
        e = np.stack([p - off, v - 1.0], axis=2)                       # (B, N, 2, m)
        u = -np.einsum("ijs,bjsm->bim", K3, e, optimize=True)
        d = np.sqrt(((p[:, :, None] - obs) ** 2).sum(-1))                # obstacle distances
        u = np.where(d[..., :1] < 0.0, 0.0, u)
        p, v = p + dt * v + 0.5 * dt * dt * u, v + dt * u
        return B

    return step


# ---------------------------------------------------------------- peers
def mpe2_case(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mod = __import__(f"mpe2.{name}", fromlist=["parallel_env"])
        env = mod.parallel_env(N=N, max_cycles=10**9, continuous_actions=True)
        env.reset(seed=0)
    for a in env.possible_agents:
        env.action_space(a).seed(0)
    pool = [{a: env.action_space(a).sample() for a in env.possible_agents} for _ in range(POOL)]
    k = [0]

    def step():
        k[0] = (k[0] + 1) % POOL
        env.step(pool[k[0]])
        return 1

    return step


def vmas_case(B: int):
    import torch
    import vmas

    env = vmas.make_env("navigation", num_envs=B, device="cpu", continuous_actions=True, n_agents=N, seed=0)
    env.reset()
    g = torch.Generator().manual_seed(0)
    pool = [[torch.rand(B, 2, generator=g) * 2 - 1 for _ in range(N)] for _ in range(POOL)]
    k = [0]

    def step():
        k[0] = (k[0] + 1) % POOL
        env.step(pool[k[0]])
        return B

    return step


#: JaxMARL's compile times [s] (first two calls: its state's weak types compile a second time),
#: excluded from the rates and reported apart
COMPILE: dict[str, float] = {}
SCAN_STEPS = 100  # env steps per call of the fused scan


def jaxmarl_case(B: int, fused: bool, name: str):
    """JaxMARL's MPE ``simple_spread`` (10 agents, 10 landmarks, continuous actions), B copies.

    ``fused``: ``SCAN_STEPS`` steps per call in one jitted ``lax.scan`` of the vmapped step;
    else one jitted vmapped step per call. Actions are drawn once and reused.
    """
    import jax
    import jaxmarl
    from jaxmarl.environments.mpe.default_params import CONTINUOUS_ACT

    env = jaxmarl.make("MPE_simple_spread_v3", num_agents=N, num_landmarks=N, action_type=CONTINUOUS_ACT)
    keys = jax.random.split(jax.random.PRNGKey(0), B)
    _, state = jax.vmap(env.reset)(keys)
    acts = {a: jax.random.uniform(jax.random.PRNGKey(i), (B, 5)) for i, a in enumerate(env.agents)}
    one = jax.vmap(env.step_env)
    if fused:
        def roll(st):
            return jax.lax.scan(lambda x, _: (one(keys, x, acts)[1], None), st, None, length=SCAN_STEPS)[0]
        call = jax.jit(roll)
    else:
        jitted = jax.jit(one)

        def call(st):
            return jitted(keys, st, acts)[1]
    box = [state]
    t0 = time.perf_counter()
    for _ in range(2):
        box[0] = call(box[0])
    jax.block_until_ready(box[0])
    COMPILE[name] = time.perf_counter() - t0

    def step():
        box[0] = call(box[0])
        jax.block_until_ready(box[0])
        return B * (SCAN_STEPS if fused else 1)

    return step


def navground_world():
    """``Formation-MovingObstacle-v0``'s team in navground: 10 ORCA agents (omnidirectional,
    1 m/s, each sensing 5 m around it) driving 40 m ahead from their slots, and a dummy agent
    of the obstacle's radius and velocity crossing them."""
    from navground import core, sim

    import formation_env as fe

    sc = fe.get_scenario(ID)
    world = sim.World()
    for x, y in sc.desired(0.0)[0]:
        a = sim.Agent(radius=sc.vehicle_radius, kinematics=core.kinematics.OmnidirectionalKinematics(max_speed=2.0),
                      behavior=core.behaviors.ORCABehavior(),
                      task=sim.tasks.WaypointsTask([(float(x) + 40.0, float(y))], False, 0.2),
                      state_estimations=[sim.state_estimations.BoundedStateEstimation(range=5.0)])
        a.pose = core.Pose2((float(x), float(y)), 0.0)
        a.behavior.optimal_speed = 1.0
        a.behavior.safety_margin = 0.1
        world.add_agent(a)
    ob = sc.obstacles[0]
    o = sim.Agent(radius=ob.radius, kinematics=core.kinematics.OmnidirectionalKinematics(max_speed=2.0),
                  behavior=core.behaviors.DummyBehavior(),
                  task=sim.tasks.WaypointsTask([tuple(map(float, ob.center + 40 * ob.velocity))], False, 0.2))
    o.pose = core.Pose2(tuple(map(float, ob.center)), float(np.pi))
    o.behavior.optimal_speed = float(np.linalg.norm(ob.velocity))
    world.add_agent(o)
    return world, sc.n_steps, sc.dt


def navground_episode():
    """One whole navground episode per call (world built, then ``world.run``: C++ throughout)."""
    navground_world()                                           # import and check once

    def step():
        world, steps, dt = navground_world()
        world.run(steps=steps, time_step=dt)
        return steps

    return step


def fe_episode(reference: bool):
    """One whole ``formation_env.simulate`` episode per call (recording and metrics included)."""
    import formation_env as fe

    sc = fe.get_scenario(ID)
    policy = fe.NashNSBBCPolicy(sc) if reference else fe.make_policy("zero", sc)

    def step():
        fe.simulate(sc, policy, seed=0)
        return sc.n_steps

    return step


def blas_info() -> list[dict]:
    """The BLAS / OpenMP pools loaded, with their thread counts (threadpoolctl)."""
    from threadpoolctl import threadpool_info

    return [{k: d.get(k) for k in ("user_api", "internal_api", "version", "num_threads")} for d in threadpool_info()]


def peak_memory_mb(B: int, reference: bool) -> float:
    """Peak Python/numpy allocation [MB] of building and stepping the vector env (tracemalloc)."""
    tracemalloc.start()
    step = fe_vector(B, reference)
    for _ in range(10):
        step()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--seconds", type=float, default=0.5, help="timing window per case and repeat")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 4096])
    ap.add_argument("--json", default="benchmarks/throughput.json")
    args = ap.parse_args()
    from formation_env.progress import Progress

    # groups: each case with the peers it is compared to, timed next to each other in every
    # repeat, the peer between the two cases compared to it (the machine's speed drifts by up to
    # 2x over tens of seconds, so a ratio is taken within a repeat and its median over repeats
    # reported); the order flips every repeat
    sizes, top = args.sizes, max(args.sizes)
    groups = [{"formation_env PettingZoo, random": lambda: fe_parallel(False),
               "MPE2 simple_spread": lambda: mpe2_case("simple_spread_v3"),
               "formation_env PettingZoo, reference": lambda: fe_parallel(True),
               "MPE2 simple_formation": lambda: mpe2_case("simple_formation_v1")},
              # whole episodes, one at a time: simulate with the reference against navground's C++ loop
              {"formation_env simulate episode, reference": lambda: fe_episode(True),
               "navground ORCA episode": navground_episode,
               "formation_env simulate episode, zero": lambda: fe_episode(False)}]
    for B in sizes:
        group = {f"formation_env vector B={B}, random": lambda B=B: fe_vector(B, False),
                 f"VMAS navigation B={B}": lambda B=B: vmas_case(B),
                 f"JaxMARL spread scan B={B}": lambda B=B: jaxmarl_case(B, True, f"JaxMARL spread scan B={B}"),
                 f"formation_env vector B={B}, reference": lambda B=B: fe_vector(B, True),
                 f"JaxMARL spread step B={B}": lambda B=B: jaxmarl_case(B, False, f"JaxMARL spread step B={B}")}
        if B == top:
            group[f"formation_env vector B={B}, random, reference_info=True"] = lambda B=B: fe_vector(B, False, True)
            group[f"formation_env vector B={B}, reference, whole episodes"] = lambda B=B: fe_vector_episodes(B)
            group[f"numpy floor B={top}"] = lambda: numpy_floor(top)
        groups.append(group)
    steppers, skipped = [], []
    for group in groups:
        made = {}
        for name, make in group.items():
            try:
                made[name] = make()
            except ImportError as exc:
                skipped.append(f"{name} ({exc.name} missing; bash scripts/setup.sh bench)")
        steppers.append(made)
    names = [name for made in steppers for name in made]
    samples = {name: [] for name in names}
    with Progress(args.repeats * len(names), "measuring") as bar:
        for r in range(args.repeats):
            for made in steppers[::1 - 2 * (r % 2)]:
                for name, step in list(made.items())[::1 - 2 * (r % 2)]:
                    samples[name].append(_timed(step, args.seconds))
                    bar.update()
    med = {k: statistics.median(v) for k, v in samples.items()}
    memory = {f"vector B={max(args.sizes)}, {'reference' if r else 'random'}": peak_memory_mb(max(args.sizes), r)
              for r in (False, True)}

    def ratio(a, b):
        """Median over repeats of a's rate over b's, both timed in the same repeat."""
        if a not in samples or b not in samples:
            return None
        return statistics.median(x / y for x, y in zip(samples[a], samples[b], strict=True))

    def fmt(x):
        if x is None:
            return "–"
        return f"{x:.1f}×" if x >= 1 else f"{x:.2g}×"

    ratios, of_medians = {}, {}
    rows = ["| case | env steps/s (median) | min – max | vs MPE2 spread | vs navground ORCA | vs VMAS same B "
            "| vs JaxMARL scan same B | vs numpy floor |",
            "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name in names:
        lo, hi = min(samples[name]), max(samples[name])
        B = next((B for B in sizes if f"vector B={B}," in name), None)
        ours = name.startswith("formation_env")
        r = {"MPE2 simple_spread": ratio(name, "MPE2 simple_spread") if "PettingZoo" in name else None,
             "navground ORCA": ratio(name, "navground ORCA episode") if ours and "simulate episode" in name else None,
             "VMAS same B": ratio(name, f"VMAS navigation B={B}") if B else None,
             "JaxMARL scan same B": ratio(name, f"JaxMARL spread scan B={B}") if B else None,
             "numpy floor": ratio(name, f"numpy floor B={top}") if B == top else None}
        peers = {"MPE2 simple_spread": "MPE2 simple_spread", "navground ORCA": "navground ORCA episode",
                 "VMAS same B": f"VMAS navigation B={B}", "JaxMARL scan same B": f"JaxMARL spread scan B={B}",
                 "numpy floor": f"numpy floor B={top}"}
        if any(v is not None for v in r.values()):
            ratios[name] = {k: v for k, v in r.items() if v is not None}
            of_medians[name] = {k: med[name] / med[peers[k]] for k in ratios[name]}
        rows.append(f"| {name} | {med[name]:,.0f} | {lo:,.0f} – {hi:,.0f} | {fmt(r['MPE2 simple_spread'])} | "
                    f"{fmt(r['navground ORCA'])} | {fmt(r['VMAS same B'])} | {fmt(r['JaxMARL scan same B'])} | "
                    f"{fmt(r['numpy floor'])} |")
    print("\n".join(rows))
    blas = blas_info()
    from formation_env.threads import SPLIT_ROWS, kernel_threads
    kernel = kernel_threads()
    print("\nthreads: " + ", ".join(f"{d['internal_api']} {d['version']}: {d['num_threads']}" for d in blas)
          + " (threadpoolctl; formation_env's blas_threads option unset: BLAS as loaded); formation_env's "
          f"compiled kernels: {kernel} threads for batches of {SPLIT_ROWS} rows or more (kernel_threads unset: "
          "every usable CPU); JaxMARL/XLA uses its own thread pool")
    if COMPILE:
        print("JaxMARL compile (first two calls, excluded): "
              + ", ".join(f"{k}: {v:.2f} s" for k, v in COMPILE.items()))
    print("\npeak memory (tracemalloc): " + ", ".join(f"{k}: {v:.0f} MB" for k, v in memory.items()))
    for s in skipped:
        print("skipped:", s)
    with open(args.json, "w") as fh:
        json.dump({"samples": samples, "median": med, "paired_ratio_median": ratios,
                   "ratio_of_medians": of_medians,
                   "peak_memory_mb": memory, "skipped": skipped, "threads": blas, "kernel_threads": kernel,
                   "jaxmarl_compile_seconds": COMPILE, "jaxmarl_scan_steps_per_call": SCAN_STEPS,
                   "repeats": args.repeats, "seconds": args.seconds, "machine": platform.platform(),
                   "python": platform.python_version()}, fh, indent=2)
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
