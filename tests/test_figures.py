"""The run figures say what they show: key moments, legends, clearances, the bound, the graph."""

from __future__ import annotations

import numpy as np
import pytest

import formation_env as fe
from formation_env.suite import figures as F


@pytest.fixture(scope="module")
def oncoming():
    sc = fe.get_scenario("Formation-OncomingSmallObstacle-v0")
    return fe.simulate(sc, fe.NashNSBBCPolicy(sc, avoid="all"), seed=0)


def test_key_moments_are_in_order_and_catch_the_pass_through_the_team(oncoming):
    moments = dict(F.key_moments(oncoming))
    assert list(moments) == ["first activation", "closest approach", "release", "recovered"]
    steps = list(moments.values())
    assert steps == sorted(steps)
    active = oncoming.safety_active.any(axis=1)
    assert active[moments["first activation"]] and not active[:moments["first activation"]].any()
    assert not active[moments["release"]:].any()
    slot = np.linalg.norm(oncoming.p - oncoming.p_d, axis=-1).max(axis=1)
    assert slot[moments["recovered"]] < F.RECOVERED <= slot[moments["recovered"] - 1]
    # the obstacle is inside the team's bounding box at the closest approach (the pass the audit missed)
    k = moments["closest approach"]
    c = oncoming.obs_p[k, 0, :2]
    lo, hi = oncoming.p[k, :, :2].min(axis=0), oncoming.p[k, :, :2].max(axis=0)
    assert np.all(c >= lo - 0.5) and np.all(c <= hi + 0.5)


def test_clearance_series_agrees_with_the_metrics(oncoming):
    obs, veh = F.clearance_series(oncoming)
    assert obs.min() == pytest.approx(oncoming.metrics["min_obstacle_clearance"])
    assert veh.min() == pytest.approx(oncoming.metrics["min_vehicle_clearance"])


def labels(fig):
    return {t.get_text() for leg in fig.legends + [a.get_legend() for a in fig.axes if a.get_legend()]
            for t in leg.get_texts()}


def test_phase_plane_panels_and_legend(oncoming):
    fig = F.phase_plane(oncoming)
    titles = [a.get_title() for a in fig.axes if a.get_visible()]
    assert [t.split(",")[0][4:] for t in titles] == ["first activation", "closest approach", "release", "recovered"]
    got = labels(fig)
    for want in ("vehicle 0 (leader)", "desired slot", "obstacle", "safety circle d", "obstacle velocity (× 2 s)"):
        assert want in got
    assert "contact" not in got  # no contact in this run: no contact mark in the legend


def test_contacts_are_marked():
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    res = fe.simulate(sc, fe.make_policy("nash", sc), seed=0)  # no avoidance: the team runs into it
    assert res.metrics["min_obstacle_clearance"] < 0
    fig = F.phase_plane(res)
    assert "contact" in labels(fig)
    red = [c for a in fig.axes for c in a.collections if c.get_facecolor().size
           and np.allclose(c.get_facecolor()[0][:3], (1, 0, 0))]
    assert red  # red crosses at the vehicles in contact


def test_static_single_panel_labels_each_snapshot_with_its_time():
    sc = fe.get_scenario("Formation-StaticObstacleLeader-v0")
    res = fe.simulate(sc, fe.NashNSBBCPolicy(sc), seed=0)
    fig = F.phase_plane(res)
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert len(texts) >= 4 and all(t.endswith(" s") for t in texts)
    assert len(fig.axes[0].patches) == 2  # the obstacle and its safety circle, once


def test_controls_draw_the_bound_when_it_is_within_reach():
    def controls(**changes):
        sc = fe.get_scenario("Formation-StaticObstacleLeader-v0", **changes)   # the leader's peak is ~0.8 m/s²
        return F.leader_controls(fe.simulate(sc, fe.NashNSBBCPolicy(sc), seed=0))

    far = controls()                                                           # u_max = 10
    assert "±u_max" not in labels(far) and "off the scale" in far._suptitle.get_text()
    near = controls(u_max=1.0)
    assert "±u_max" in labels(near) and "off the scale" not in near._suptitle.get_text()


def test_formation_graph_has_every_edge_and_vehicle():
    f = fe.get_scenario("Formation-MovingObstacle-v0").formation
    ax = F.formation_graph(f).axes[0]
    texts = [t.get_text() for t in ax.texts]
    assert {f"e{k}" for k in range(len(f.edges))} <= set(texts)
    assert {str(i) for i in range(f.n_vehicles)} <= set(texts)


def test_clearance_plot_shows_contact_and_safety_lines(oncoming):
    got = labels(F.clearances(oncoming))
    assert "contact" in got and any(x.startswith("safety circle") for x in got)
