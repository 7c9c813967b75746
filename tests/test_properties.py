"""Property tests: any value in any field is either taken, with finite results, or refused by name.

Hypothesis draws values of every kind (NaN, infinities, huge and negative numbers, bools,
strings, None, complex numbers, lists, arrays of odd shapes and dtypes) for each field of the
task's building blocks, the environments' options, actions and seeds. Each example must end
in one of the package's errors or in finite numbers; anything else (another exception, NaN, a
hang past ``guards.HANG`` seconds) fails. Wall-clock deadlines per example are off: this machine is
noisy and speed is for the benchmarks; only a hang is a failure.
"""

from __future__ import annotations

import dataclasses
import signal
import warnings

import numpy as np
import pytest
from guards import no_hang
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import formation_env as fe
from formation_env.errors import FormationEnvError

SCENARIO = "Formation-StaticObstacle-v0"
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**12, 10**12), st.booleans(),
    st.text(max_size=3), st.none(), st.complex_numbers(max_magnitude=10), st.just(np.float32(0.5)),
    st.just(np.int64(3)),
)
anything = st.one_of(scalars, st.lists(scalars, max_size=3), st.tuples(scalars, scalars))


def taken_or_refused(fn, check=None):
    """``fn()`` returns (then ``check`` of its value must hold) or raises a package error."""
    with no_hang():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                value = fn()
            except FormationEnvError:
                return None
        if check is not None:
            check(value)
    return value


def finite(*arrays):
    for a in arrays:
        assert np.all(np.isfinite(np.asarray(a, float))), a


def fields(cls):
    return [f.name for f in dataclasses.fields(cls) if not f.name.startswith("_")]


# ------------------------------------------------------------------ the task's building blocks
BASE_FORMATION = dict(offsets=[[0, 0], [-1, 0.5], [-1, -0.5]], edges=[(0, 1), (0, 2), (1, 2)])


@pytest.mark.parametrize("field", fields(fe.Formation))
@FAST
@given(value=anything)
def test_formation_fields(field, value):
    def check(f):
        finite(f.offsets, f.laplacian(), f.running_weights, f.terminal_weights)
        assert all(isinstance(i, int) for e in f.edges for i in e)  # nothing truncated into an index

    taken_or_refused(lambda: fe.Formation(**{**BASE_FORMATION, field: value}), check)


@FAST
@given(edges=st.lists(st.tuples(anything, anything), max_size=4))
def test_formation_edges(edges):
    taken_or_refused(lambda: fe.Formation(**{**BASE_FORMATION, "edges": edges}))


@pytest.mark.parametrize("field", fields(fe.Obstacle))
@FAST
@given(value=anything)
def test_obstacle_fields(field, value):
    base = dict(center=(5.0, 0.0), radius=1.0)

    def check(ob):
        finite(ob.center, ob.velocity, ob.radius, ob.appear_time)
        assert ob.radius > 0 and ob.appear_time >= 0

    taken_or_refused(lambda: fe.Obstacle(**{**base, field: value}), check)


@pytest.mark.parametrize("field", fields(fe.RandomObstacles))
@FAST
@given(value=anything)
def test_random_obstacles_fields(field, value):
    def check(ro):
        assert ro.speed[0] >= 0 and ro.radius[0] > 0 and ro.count >= 1
        sc = fe.get_scenario("Formation-RandomObstacles-v0", random_obstacles=ro)
        try:
            drawn = sc.realize(np.random.default_rng(0))
        except FormationEnvError:  # "could not place": refused by name, fine
            return
        for ob in drawn.obstacles:
            finite(ob.center, ob.velocity, ob.radius)

    taken_or_refused(lambda: fe.RandomObstacles(**{field: value}), check)


@pytest.mark.parametrize("field", ["duration", "dt", "leader_weight", "leader_terminal_weight", "control_weight",
                                   "vehicle_radius", "u_max", "init_noise", "obstacles", "formation", "reference",
                                   "random_obstacles", "reference_policy", "description"])
@FAST
@given(value=anything)
def test_scenario_changes(field, value):
    def check(sc):
        if sc.n_steps > 10_000:
            return
        env = taken_or_refused(lambda: fe.parallel_env(sc, reference_info=False))
        if env is None:
            return
        obs, _ = env.reset(seed=0)
        _, rew, *_ = env.step({a: np.zeros(sc.formation.dim) for a in env.agents})
        finite(list(obs.values()), list(rew.values()))

    taken_or_refused(lambda: fe.get_scenario(SCENARIO, **{field: value}), check)


@pytest.mark.parametrize("cls", [fe.Circle, fe.StraightLine, fe.Waypoints])
@FAST
@given(a=anything, b=anything, c=anything)
def test_references(cls, a, b, c):
    args = {fe.Circle: ((0, 0), a, b, c), fe.StraightLine: (a, b), fe.Waypoints: ([[0, 0], [5, 1], a], b)}[cls]

    def check(ref):
        finite(*ref(np.linspace(0, 40, 9)))

    taken_or_refused(lambda: cls(*args), check)


# ------------------------------------------------------------------ controllers and the suite
@pytest.mark.parametrize("cls", [fe.NashNSBParams, fe.NSBParams, fe.Perturbation, fe.EnvOptions])
@FAST
@given(data=st.data())
def test_parameter_fields(cls, data):
    field = data.draw(st.sampled_from(fields(cls)))
    value = data.draw(anything)
    taken_or_refused(lambda: cls(**{field: value}))


# ------------------------------------------------------------------ environments: actions and seeds
ENV = fe.parallel_env(SCENARIO, reference_info=False)
VEC = fe.FormationVectorEnv(2, scenario=SCENARIO, reference_info=False)

dtypes = st.sampled_from([np.float64, np.float32, np.int64, np.bool_, np.complex128, np.uint8])
actions = st.one_of(
    hnp.arrays(dtypes, hnp.array_shapes(min_dims=0, max_dims=4, max_side=11),
               elements=st.sampled_from([0, 1])),
    hnp.arrays(np.float64, st.sampled_from([(2, 10, 2), (2, 2, 10), (10, 2), (2, 10, 3)]),
               elements=st.one_of(st.floats(-1e3, 1e3), st.sampled_from([np.nan, np.inf, -np.inf]))),
    anything,
)


@settings(max_examples=150, deadline=None)
@given(action=actions)
def test_vector_env_actions(action):
    VEC.reset(seed=0)

    def check(out):
        obs, rew, *_ = out
        finite(obs, rew)

    taken_or_refused(lambda: VEC.step(action), check)


@settings(max_examples=100, deadline=None)
@given(action=st.one_of(actions, st.lists(anything, max_size=3)))
def test_pettingzoo_actions(action):
    ENV.reset(seed=0)

    def check(out):
        obs, rew, *_ = out
        finite(list(obs.values()), list(rew.values()))

    taken_or_refused(lambda: ENV.step({a: action for a in ENV.agents}), check)


@settings(max_examples=100, deadline=None)
@given(seed=st.one_of(anything, st.integers(-5, 2**70), st.lists(st.integers(-3, 5), min_size=2, max_size=2)))
def test_seeds(seed):
    taken_or_refused(lambda: ENV.reset(seed=seed), lambda out: finite(list(out[0].values())))
    taken_or_refused(lambda: VEC.reset(seed=seed), lambda out: finite(out[0]))


def test_a_circle_too_tight_to_turn_is_refused_not_turned_into_nan():
    # found by hypothesis: a subnormal radius made speed / radius infinite and the reference NaN at t = 0
    with pytest.raises(fe.InvalidArgumentError, match="turns at inf rad/s"):
        fe.Circle(np.zeros(2), 2.225073858507e-311, 1.0)
    with pytest.raises(fe.InvalidArgumentError, match="centripetal acceleration"):
        fe.Circle(np.zeros(2), 1e-3, 100.0)             # 1e5 rad/s is allowed, 1e7 m/s^2 is not
    assert np.isfinite(fe.Circle(np.zeros(2), 1e-3, 1.0)(np.linspace(0, 40, 9))[0]).all()


def test_the_hang_guard_fails_a_call_that_hangs_and_lets_nested_calls_through():
    import time

    with pytest.raises(TimeoutError, match="hung"):
        with no_hang(0.2):
            time.sleep(5)
    assert signal.getitimer(signal.ITIMER_REAL)[0] == 0      # the timer is cleared after
    assert taken_or_refused(lambda: taken_or_refused(lambda: 3)) == 3
