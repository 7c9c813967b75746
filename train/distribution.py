"""Whether a scenario lies inside a training scenario's distribution, and if not, why.

A learned policy is scored on held-out seeds of its training scenario and on the suite's other
scenarios; only the first are in distribution. :func:`outside` lists what puts a scenario
outside what a training scenario draws:

* the team and the task: formation, dt, duration, u_max, the game weights, vehicle radius;
* the initial noise: more than the training scenario's;
* the obstacles: more of them than it draws, or one whose radius, speed, centre (static ones)
  or appearing distance ahead of the leader's reference lies outside its ranges (a moving
  obstacle's centre is not checked: the draw places it on the team's path). A scenario with
  fixed obstacles is inside a fixed-obstacle training scenario only if they are the same.

With a :class:`~formation_env.suite.episode.Perturbation` (the suite's), every draw of it must
lie inside: the start's offsets, radii and speeds scaled, centres and appear times shifted.

An empty list means inside. ``python -m train.distribution [training ID]`` prints the table for
every registered scenario.
"""

from __future__ import annotations

import sys

import numpy as np

import formation_env as fe
from formation_env.sim.scenario import full_repr

#: the fields of the task that must be equal
SAME = ("dt", "duration", "u_max", "leader_weight", "leader_terminal_weight", "control_weight", "vehicle_radius")


def _scenario(x):
    return x if isinstance(x, fe.Scenario) else fe.get_scenario(x)


def _within(lo: float, hi: float, bounds: tuple[float, float]) -> bool:
    return bounds[0] - 1e-12 <= lo and hi <= bounds[1] + 1e-12


def _span(x: float, spread: float) -> str:
    return f"{x:g}" if spread == 0 else f"{x - spread:g}–{x + spread:g}"


def _obstacle(o, ro, reference, pert) -> list[str]:
    """Why one fixed obstacle (as ``pert`` may vary it) is not one that ``ro`` (RandomObstacles) draws."""
    out = []
    speed = 0.0 if o.velocity is None else float(np.linalg.norm(o.velocity))
    dr, ds = o.radius * pert.radius_scale, speed * pert.speed_scale
    if not _within(o.radius - dr, o.radius + dr, ro.radius):
        out.append(f"radius {_span(o.radius, dr)} m outside {ro.radius}")
    if speed > 0 and not _within(speed - ds, speed + ds, ro.speed):
        out.append(f"speed {_span(speed, ds)} m/s outside {ro.speed}")
    c, dc = np.asarray(o.center, float), pert.obstacle_shift
    if speed == 0 and o.appear_time == 0 and not (_within(c[0] - dc, c[0] + dc, ro.x)
                                                  and _within(c[1] - dc, c[1] + dc, ro.y)):
        out.append(f"centre x {_span(c[0], dc)}, y {_span(c[1], dc)} outside x {ro.x}, y {ro.y}")
    if o.appear_time > 0:
        ahead = float(c[0] - reference(o.appear_time)[0][0])    # from the leader's reference then
        da = dc + pert.appear_shift * float(np.linalg.norm(reference(o.appear_time)[1]))
        if not _within(ahead - da, ahead + da, ro.appear_ahead):
            out.append(f"appears {_span(ahead, da)} m ahead of the reference, outside {ro.appear_ahead}")
    return out


def outside(training, scenario, perturbation=None) -> list[str]:
    """What puts ``scenario`` outside ``training``'s distribution (empty: inside); IDs or Scenarios.

    ``perturbation``: a :class:`formation_env.suite.episode.Perturbation` the scenario is
    evaluated under (the suite's), whose every draw must lie inside; None: as registered.
    """
    from formation_env.suite.episode import Perturbation

    pert = Perturbation(0.0, 0.0, 0.0, 0.0, 0.0) if perturbation is None else perturbation
    tr, sc = _scenario(training), _scenario(scenario)
    why = []
    if sc.formation != tr.formation:
        why.append(f"formation {sc.formation.name} (trained on {tr.formation.name})")
    for name in SAME:
        if getattr(sc, name) != getattr(tr, name):
            why.append(f"{name} {getattr(sc, name)!r} (trained on {getattr(tr, name)!r})")
    noise = max(sc.init_noise, pert.position)
    if noise > tr.init_noise:
        why.append(f"initial noise {noise:g} m (trained on {tr.init_noise:g})")
    ro = tr.random_obstacles
    if ro is None:                       # a fixed training task: only the same obstacles are inside
        same = (sc.random_obstacles is None and len(sc.obstacles) == len(tr.obstacles)
                and all(full_repr(a) == full_repr(b) for a, b in zip(sc.obstacles, tr.obstacles, strict=False))
                and perturbation is None)
        if not same:
            why.append("other obstacles than the training scenario's fixed ones")
        return why
    if sc.random_obstacles is not None:
        r = sc.random_obstacles
        for name in ("radius", "x", "y", "speed", "appear_ahead"):
            a, b = getattr(r, name), getattr(ro, name)
            if not _within(a[0], a[1], b):
                why.append(f"random {name} {a} beyond {b}")
        if r.count > ro.count:
            why.append(f"{r.count} random obstacles (trained on {ro.count})")
        return why
    if len(sc.obstacles) > ro.count:
        why.append(f"{len(sc.obstacles)} obstacles (trained on {ro.count})")
    for k, o in enumerate(sc.obstacles):
        why += [f"obstacle {k}: {w}" for w in _obstacle(o, ro, sc.reference, pert)]
    return why


def table(training: str = "Formation-RandomObstacles-v0") -> str:
    """A Markdown table of every registered scenario against ``training``: as registered, and
    under the suite's default perturbation."""
    from formation_env.suite.episode import Perturbation

    def cell(why):
        return "yes" if not why else "no: " + "; ".join(why)
    out = [f"| scenario | inside `{training}`'s distribution, as registered? | under the suite's perturbation? |",
           "|---|---|---|"]
    for sid in fe.list_scenarios():
        out.append(f"| {sid} | {cell(outside(training, sid))} | {cell(outside(training, sid, Perturbation()))} |")
    return "\n".join(out)


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m train.distribution", description=__doc__.splitlines()[0])
    ap.add_argument("training", nargs="?", default="Formation-RandomObstacles-v0", help="the training scenario's ID")
    args = ap.parse_args(argv)
    try:
        print(table(args.training))
    except fe.FormationEnvError as exc:
        print(f"train.distribution: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
