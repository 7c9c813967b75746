"""The registry, scenario validation, and the thesis's outcomes with the reference controller."""

import dataclasses
import re

import numpy as np
import pytest

import formation_env as fe
from formation_env.scenarios import BUILTIN_SCENARIOS, THESIS_SCENARIOS

REQUIRED = ["Formation-StaticObstacle-v0", "Formation-MovingObstacle-v0", "Formation-Free-v0",
            "Formation-RandomObstacles-v0"]


def run(sid, avoid=None, seed=0, nsb=None):
    sc = fe.get_scenario(sid)
    return fe.simulate(sc, fe.NashNSBBCPolicy(sc, avoid=avoid, nsb=nsb), seed=seed)


def test_registry():
    ids = BUILTIN_SCENARIOS
    assert set(REQUIRED) <= set(ids) and set(ids) <= set(fe.list_scenarios())
    assert len(THESIS_SCENARIOS) == 12 and len(ids) == 15
    for sid in ids:
        sc = fe.get_scenario(sid)
        assert sc.id == sid and re.fullmatch(r"Formation-[A-Za-z]+-v[01]", sid)
        assert sc.dt == 0.1 and sc.formation.n_vehicles == 10
        assert fe.NashNSBBCPolicy(sc).params.horizon == 10.0


def test_unknown_ids_and_fields():
    with pytest.raises(fe.UnknownScenarioError, match="Did you mean 'Formation-MovingObstacle-v0'"):
        fe.get_scenario("Formation-MovingObstacles-v0")
    with pytest.raises(KeyError):
        fe.get_scenario("nonsense")
    with pytest.raises(TypeError, match="unknown scenario field 'duraton'.*Did you mean 'duration'"):
        fe.get_scenario("Formation-Free-v0", duraton=5.0)


def test_scenarios_are_frozen_and_validated():
    sc = fe.get_scenario("Formation-Free-v0")
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.dt = 0.2
    for bad, match in [(dict(dt=-0.1), "dt"), (dict(duration=10.05), "whole number"),
                       (dict(reference_policy=3), "reference_policy"), (dict(u_max=0.0), "u_max"),
                       (dict(reference=fe.StraightLine((0, 0, 0), (1, 0, 0))), "dimension"),
                       (dict(obstacles=(fe.Obstacle((0, 0), 1.0), "rock")), "Obstacle"),
                       (dict(vehicle_radius=float("nan")), "vehicle_radius")]:
        with pytest.raises((ValueError, TypeError), match=match):
            fe.get_scenario("Formation-StaticObstacle-v0", **bad)
    with pytest.raises(ValueError, match="already registered"):
        fe.register(sc)
    with pytest.raises(ValueError, match="needs a version"):
        fe.register(dataclasses.replace(sc, id="MyScenario"))


def test_random_scenario_is_seeded():
    sc = fe.get_scenario("Formation-RandomObstacles-v0")
    draw = lambda seed: sc.realize(np.random.default_rng(seed)).obstacles  # noqa: E731
    a, b, c = draw(1), draw(1), draw(2)
    assert len(a) == sc.n_obstacle_slots == 4
    assert all(np.array_equal(x.center, y.center) and x.radius == y.radius for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x.center, y.center) for x, y in zip(a, c, strict=True))
    kinds = {o.kind for s in range(10) for o in draw(s)}
    assert kinds == {"static", "moving", "appearing"}
    r1, r2 = run("Formation-RandomObstacles-v0", seed=5), run("Formation-RandomObstacles-v0", seed=5)
    np.testing.assert_array_equal(r1.p, r2.p)


# ------------------------------------------------------------------ thesis outcomes
def test_fig_7_2_leader_avoids_with_3r_and_the_triangle_holds():
    m = run("Formation-StaticObstacleLeader-v0").metrics
    assert m["vehicles_in_contact"] == 0 and m["min_obstacle_clearance"] > 0
    assert m["formation_error_peak"] < 0.05        # the whole triangle moves, shape intact
    assert m["avoidance_share"] > 0


def test_fig_7_5_leader_avoids_with_r_and_followers_enter():
    res = run("Formation-StaticObstacleLeaderTight-v0")
    assert res.metrics["vehicles_in_contact"] >= 1
    assert res.metrics["formation_error_peak"] < 0.05   # the shape is kept, into the obstacle
    # the leader itself stays out: the reference it follows keeps d = r from the centre
    lead = np.linalg.norm(res.p[:, 0] - res.obs_p[:, 0], axis=-1)
    assert lead.min() > res.obs_r[0] - 0.1


def test_leader_only_avoidance_on_the_command_alone_would_fail():
    # what the design notes warn of: with no avoidance at all, the team drives into it
    assert run("Formation-StaticObstacle-v0", avoid="none").metrics["vehicles_in_contact"] >= 1


@pytest.mark.parametrize("sid", [s for s in THESIS_SCENARIOS])
def test_every_vehicle_avoiding_no_contact_and_formation_recovers(sid):
    res = run(sid, avoid="all")
    m = res.metrics
    assert m["obstacle_collisions"] == 0 and m["min_obstacle_clearance"] > 0
    assert m["vehicle_collisions"] == 0
    assert m["formation_error_final"] < 0.05 and np.isfinite(m["recovery_time"])
    assert m["avoidance_share"] > 0


def test_fig_7_6_formation_breaks_during_avoidance_then_returns():
    m = run("Formation-StaticObstacle-v0", avoid="all").metrics
    assert m["formation_error_peak"] > 0.3 and m["formation_error_final"] < 0.01


def test_fig_7_21_small_oncoming_obstacle_no_graze():
    m = run("Formation-OncomingSmallObstacle-v0").metrics
    assert m["vehicles_in_contact"] == 0 and m["min_obstacle_clearance"] > 0.2
    # what it takes: acting before the circle. The switched layer activated only inside the
    # safety circle (the thesis's rule) lets the fast small obstacle reach vehicles, as in the
    # thesis's Fig. 7.21; the barrier constraint of the default acts as early as it must
    close = run("Formation-OncomingSmallObstacle-v0", nsb=fe.NSBParams(activation="switched", lookahead=0.0)).metrics
    assert close["vehicles_in_contact"] >= 1


def test_free_run_converges():
    m = run("Formation-Free-v0").metrics
    assert m["formation_error_peak"] > 0.3 and m["formation_error_final"] < 1e-3
    assert m["avoidance_share"] < 0.05 and m["obstacle_collisions"] == 0


def test_simulate_bad_input():
    sc = fe.get_scenario("Formation-Free-v0")
    with pytest.raises(fe.UnknownScenarioError, match="Formation-Free-v0"):
        fe.simulate("Formation-Fre-v0", fe.NashNSBBCPolicy(sc))
    with pytest.raises(TypeError, match="Scenario"):
        fe.simulate(3, fe.NashNSBBCPolicy(sc))
    with pytest.raises(fe.PolicyMismatchError, match="dt 0.1 vs 0.05"):
        fe.simulate(fe.get_scenario("Formation-Free-v0", dt=0.05), fe.NashNSBBCPolicy(sc))
    with pytest.raises(fe.FormationEnvError, match="seed"):
        fe.simulate(sc, fe.NashNSBBCPolicy(sc), seed=1.5)
    with pytest.raises(ValueError, match="accelerations"):
        fe.simulate(sc, lambda s: np.zeros(3))
    with pytest.raises(ValueError, match="must be finite"):
        fe.simulate(sc, lambda s: np.full((1, 10, 2), np.nan))
    with pytest.raises(ValueError, match="outside the bound"):
        fe.simulate(sc, lambda s: np.full((1, 10, 2), 2 * sc.u_max))


def test_random_obstacles_keep_their_gap_and_are_avoided():
    sc = fe.get_scenario("Formation-RandomObstacles-v0")
    times = np.arange(0, sc.duration, 0.1)
    for seed in range(10):
        res = fe.simulate(sc, fe.NashNSBBCPolicy(sc), seed=seed)
        obs = res.scenario.obstacles
        for a in range(len(obs)):
            for b in range(a):
                path = lambda o: o.center + np.outer(times, o.velocity)  # noqa: E731
                gap = np.linalg.norm(path(obs[a]) - path(obs[b]), axis=1).min() - obs[a].radius - obs[b].radius
                assert gap >= sc.random_obstacles.gap - 0.05
        # seed 6 once had a vehicle pushed into an obstacle by its neighbour's task
        assert res.metrics["obstacle_collisions"] == 0 and res.metrics["vehicle_collisions"] == 0, seed


@pytest.mark.parametrize("sid", ["Formation-TwoObstaclesInLine-v0", "Formation-OncomingBigObstacle-v0"])
def test_hysteresis_keeps_the_switched_task_from_chattering(sid):
    def toggles(h):
        res = run(sid, avoid="all", nsb=fe.NSBParams(activation="switched", hysteresis=h))
        return np.abs(np.diff(res.safety_active.astype(int), axis=0)).sum(axis=0)

    with_band, without = toggles(0.2), toggles(0.0)
    assert with_band.max() <= 10                   # at most 5 hand-overs per vehicle in 40 s
    assert with_band.sum() < 0.75 * without.sum()  # the band removes a good share of them


def test_no_episode_starts_in_a_collision():
    sc = fe.get_scenario("Formation-Free-v0")           # init_noise 0.5 m on a 1 m spacing
    from formation_env.sim.scenario import INITIAL_GAP
    for seed in range(200):
        p, _ = sc.initial_state(np.random.default_rng(seed))
        d = np.linalg.norm(p[:, None] - p[None], axis=-1)[~np.eye(10, dtype=bool)]
        assert d.min() >= 2 * sc.vehicle_radius + INITIAL_GAP
    with pytest.raises(fe.InvalidArgumentError, match="slots of vehicles 0 and 1 are 0.1 m apart"):
        fe.get_scenario("Formation-Free-v0", init_noise=0.01, formation=fe.triangle(4, 0.1))   # they touch
    tight = fe.get_scenario("Formation-Free-v0", init_noise=0.02, formation=fe.triangle(4, 0.21))  # < 0.3 m always
    with pytest.raises(fe.InvalidArgumentError, match="init_noise"):                    # no draw keeps 0.1 m
        tight.initial_state(np.random.default_rng(0))


def test_no_episode_starts_on_an_obstacle():
    ob = fe.Obstacle((0.0, 0.6), 0.3)                      # 0.05 m from the leader's surface
    with pytest.raises(fe.InvalidArgumentError, match="obstacles.0. is .* from vehicle 0 at t = 0"):
        fe.get_scenario("Formation-StaticObstacle-v0", obstacles=(ob,), formation=fe.triangle(4, 1.0),
                        reference=fe.StraightLine((0.0, 0.0), (1.0, 0.0)), init_noise=0.0, vehicle_radius=0.25)
    sc = fe.get_scenario("Formation-Free-v0", obstacles=(fe.Obstacle((0.0, 0.9), 0.3),))   # noise 0.5: redrawn
    for seed in range(100):
        p, _ = sc.initial_state(np.random.default_rng(seed))
        assert (np.linalg.norm(p - (0.0, 0.9), axis=1) - 0.3 - sc.vehicle_radius).min() >= 0.1
    ro = fe.RandomObstacles(count=3, x=(-2.0, 2.0), y=(-2.0, 2.0), radius=(0.3, 0.6), gap=0.0)
    rs = fe.get_scenario("Formation-RandomObstacles-v0", random_obstacles=ro)
    for seed in range(50):                                  # drawn around the start, never on it
        real = rs.realize(np.random.default_rng(seed))
        p, _ = real.initial_state(np.random.default_rng(seed))
        for ob in real.obstacles:
            if ob.appear_time == 0:
                assert (np.linalg.norm(p - ob.center, axis=1) - ob.radius - rs.vehicle_radius).min() >= 0.1


def test_random_obstacles_start_again_when_the_first_ones_leave_no_room():
    sc = fe.get_scenario("Formation-RandomObstacles-v0")
    times = np.arange(0, sc.duration, 0.25)
    for seed in (3587, 3876, 8479):  # seeds whose first obstacles once left no room for the fourth
        obs = sc.realize(np.random.default_rng(seed)).obstacles
        assert len(obs) == sc.random_obstacles.count
        for a in range(len(obs)):
            for b in range(a):
                d = np.linalg.norm(obs[a].center + np.outer(times, obs[a].velocity)
                                   - obs[b].center - np.outer(times, obs[b].velocity), axis=1)
                assert d.min() - obs[a].radius - obs[b].radius >= sc.random_obstacles.gap


def test_the_thesis_preset_sinks_into_the_safety_circle():
    """eq. 36 read literally (velocity-level output as an acceleration, Λ_o = 0.01): the design notes' failure."""
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    for name, deepest in (("nash-nsb-thesis", 0.3), ("nash-nsb-all", None)):
        res = fe.simulate(sc, fe.make_policy(name, sc))
        ratio = (np.linalg.norm(res.p[:, :, None] - res.obs_p[:, None], axis=-1) / res.safety_radius).min()
        if deepest is None:
            assert ratio > 0.95 and res.metrics["vehicles_in_contact"] == 0     # the default holds the circle
        else:
            assert ratio < deepest and res.metrics["vehicles_in_contact"] >= 5  # sinks to about 0.13 d


def test_leader_mode_choices_are_parameters():
    sc = fe.get_scenario("Formation-StaticObstacleLeader-v0")
    base = fe.NASH_NSB_PRESETS["nash-nsb-leader-3r"]
    default = fe.simulate(sc, fe.NashNSBBCPolicy(sc, params=base)).metrics
    fast = fe.simulate(sc, fe.NashNSBBCPolicy(sc, params=dataclasses.replace(base, leader_return_stiffness=4.0)))
    alone = fe.simulate(sc, fe.NashNSBBCPolicy(sc, params=dataclasses.replace(
        base, broadcast_reference_acceleration=False))).metrics
    assert default["vehicles_in_contact"] == 0 and fast.metrics["vehicles_in_contact"] >= 1   # ω = 2 rad/s
    assert default["formation_error_rms"] < 1e-3 < alone["formation_error_rms"]   # followers lag without it
    with pytest.raises(ValueError, match="leader_return_stiffness"):
        fe.NashNSBParams(leader_return_stiffness=0.0)
    with pytest.raises(TypeError, match="broadcast_reference_acceleration"):
        fe.NashNSBParams(broadcast_reference_acceleration="yes")


def test_fig_7_5_the_leader_and_five_followers_touch():
    res = run("Formation-StaticObstacleLeaderTight-v0")
    d = np.linalg.norm(res.p[:, :, None] - res.obs_p[:, None], axis=-1) - res.obs_r - res.scenario.vehicle_radius
    assert sorted(np.flatnonzero((d < 0).any(axis=(0, 2))).tolist()) == [0, 1, 3, 4, 6, 7]


def test_figs_7_37_to_7_40_the_leader_avoids_the_pair_on_its_path():
    new = fe.simulate(fe.get_scenario("Formation-TwoObstaclesSideBySide-v1"),
                      fe.make_policy("nash-nsb-all", fe.get_scenario("Formation-TwoObstaclesSideBySide-v1")))
    old = fe.simulate(fe.get_scenario("Formation-TwoObstaclesSideBySide-v0"),
                      fe.make_policy("nash-nsb-all", fe.get_scenario("Formation-TwoObstaclesSideBySide-v0")))
    assert new.safety_active[:, 0].any() and not old.safety_active[:, 0].any()   # v0's leader never engaged
    m = new.metrics
    assert m["obstacle_collisions"] == 0 and m["vehicle_collisions"] == 0 and m["formation_error_final"] < 0.05
    assert "Formation-TwoObstaclesSideBySide-v1" in THESIS_SCENARIOS
    assert "Formation-TwoObstaclesSideBySide-v0" not in THESIS_SCENARIOS
