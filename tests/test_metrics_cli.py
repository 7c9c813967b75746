"""Metrics against hand-computed values; the formation-env command end to end."""

import json
import math

import numpy as np
import pytest

import formation_env as fe
from formation_env.cli import main


def test_metrics_on_a_constructed_trajectory():
    f = fe.Formation([[0, 0], [0, -1]], [(0, 1)])
    t = np.arange(4.0)
    p = np.array([[[0, 0], [0, -1]],
                  [[1, 0], [1, -0.5]],      # shape error 0.5
                  [[2, 0], [2, -0.8]],      # shape error 0.2; vehicle 0 touches the obstacle
                  [[3, 0], [3, -1]]], float)
    ref = np.array([[0, 0], [1, 0], [2, 0], [3, 0.3]], float)
    u = np.zeros((3, 2, 2))
    u[0, 0] = (1, 0)
    obs_p = np.broadcast_to([[2.0, 0.5]], (4, 1, 2))
    present = np.array([[True], [True], [True], [False]])   # gone at t = 3
    active = np.zeros((3, 2), bool)
    active[1, 1] = True
    m = fe.compute_metrics(t=t, p=p, u=u, p_ref_leader=ref, formation=f, vehicle_radius=0.1, obs_p=obs_p,
                           obs_r=np.array([0.5]), obs_present=present, safety_active=active,
                           saturated=np.zeros((3, 2), bool), dt=1.0)
    assert m["min_obstacle_clearance"] == pytest.approx(0.5 - 0.5 - 0.1)
    assert m["obstacle_collisions"] == 1 and m["vehicles_in_contact"] == 1
    assert m["min_vehicle_clearance"] == pytest.approx(0.5 - 0.2) and m["vehicle_collisions"] == 0
    assert m["formation_error_rms"] == pytest.approx(math.sqrt((0.25 + 0.04) / 4))
    assert m["formation_error_peak"] == pytest.approx(0.5) and m["formation_error_final"] == 0
    # last near the obstacle at t = 2 (clearance < 1 m); error below 5 cm from t = 3
    assert m["recovery_time"] == pytest.approx(1.0)
    assert m["tracking_error_rms"] == pytest.approx(0.15) and m["tracking_error_peak"] == pytest.approx(0.3)
    assert m["control_effort"] == pytest.approx(1.0)
    assert m["avoidance_share"] == pytest.approx(1 / 3) and m["saturation_share"] == 0
    # u jumps by |(1, 0)| at t = 1 (the step from u_0 to u_1): the first second is left out, so
    # counted only from t = 1 on
    assert m["max_command_jump"] == pytest.approx(1.0) and m["reactivations"] == 0
    # one obstacle contact: not contact-free; the same metrics with no contact are
    assert not fe.contact_free(m)
    assert fe.contact_free({**m, "obstacle_collisions": 0})
    assert not fe.contact_free({**m, "obstacle_collisions": 0, "vehicle_collisions": 2})


def test_contact_free_refuses_what_is_not_an_episode_s_metrics():
    with pytest.raises(fe.InvalidArgumentError, match=r"\['vehicle_collisions'\]"):
        fe.contact_free({"obstacle_collisions": 0})
    with pytest.raises(fe.ArgumentTypeError, match="a mapping.*list"):
        fe.contact_free([0, 0])


def test_command_jumps_and_reactivations_by_hand():
    from formation_env.sim.metrics import command_jump, reactivations

    t = np.arange(0, 3.01, 0.1)                                      # 31 samples, 30 steps
    u = np.zeros((30, 2, 2))
    u[3:, 0] = (3.0, 4.0)                                            # a jump of 5 at t = 0.3: start-up, skipped
    u[20:, 1] = (0.0, -1.5)                                          # 1.5 at t = 2.0
    assert command_jump(u, t) == pytest.approx(1.5)
    assert command_jump(u, t, skip=0.0) == pytest.approx(5.0)
    active = np.zeros((30, 2), bool)
    active[2:5, 0] = True        # on at 0.2, off at 0.5
    active[10:12, 0] = True      # on again at 1.0: 0.5 s after the release -> counts
    active[25:27, 0] = True      # on at 2.5, 1.3 s after the release at 1.2 -> does not
    active[0:3, 1] = True        # on from the start (no earlier release), off at 0.3
    active[12:14, 1] = True      # on at 1.2, 0.9 s after -> counts
    assert reactivations(active, t) == 2
    assert reactivations(active, t, window=0.4) == 0


def test_reactivations_count_per_task_not_handovers():
    from formation_env.sim.metrics import reactivations

    t = np.arange(0, 3.01, 0.1)
    tasks = np.zeros((30, 1, 2), bool)          # one vehicle, two tasks
    tasks[2:5, 0, 0] = True                     # task 0 on 0.2-0.5
    tasks[6:9, 0, 1] = True                     # task 1 takes over 0.1 s later: a handover
    assert reactivations(tasks, t) == 0
    assert reactivations(tasks.any(axis=2), t) == 1   # seen per vehicle it would count
    tasks[12:14, 0, 0] = True                   # task 0 again 0.7 s after its release: counts
    assert reactivations(tasks, t) == 1


def test_contact_events_count_entries_not_steps():
    f = fe.Formation([[0, 0]], [])
    xs = [5, 0.2, 0.2, 5, 0.2, 5]                     # enters twice, stays once
    p = np.array([[[x, 0]] for x in xs], float)
    m = fe.compute_metrics(t=np.arange(6.0), p=p, u=np.zeros((5, 1, 2)), p_ref_leader=p[:, 0], formation=f,
                           vehicle_radius=0.1, obs_p=np.zeros((6, 1, 2)), obs_r=np.array([0.5]),
                           obs_present=np.ones((6, 1), bool), safety_active=np.zeros((5, 1), bool),
                           saturated=np.zeros((5, 1), bool), dt=1.0)
    assert m["obstacle_collisions"] == 2


def test_cli_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for sid in fe.scenarios.BUILTIN_SCENARIOS:
        assert sid in out


def test_cli_run_writes_figures_and_metrics(tmp_path, capsys):
    assert main(["run", "Formation-CrossingObstacle-v0", "--avoid", "all", "--out", str(tmp_path), "--gif"]) == 0
    out = capsys.readouterr().out
    assert "| min_obstacle_clearance [m] |" in out
    stem = "Formation-CrossingObstacle-v0_all"
    for name in ("phase_plane", "position_errors", "controls", "clearances", "formation_graph"):
        data = (tmp_path / f"{stem}_{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert (tmp_path / f"{stem}.gif").read_bytes()[:3] == b"GIF"
    saved = json.loads((tmp_path / f"{stem}_metrics.json").read_text())
    ref = fe.simulate(fe.get_scenario("Formation-CrossingObstacle-v0"),
                      fe.NashNSBBCPolicy(fe.get_scenario("Formation-CrossingObstacle-v0"), avoid="all")).metrics
    assert saved["metrics"]["min_obstacle_clearance"] == pytest.approx(ref["min_obstacle_clearance"])


def test_cli_errors(capsys):
    assert main(["run", "Formation-MovingObstacl-v0"]) == 2
    assert "Did you mean 'Formation-MovingObstacle-v0'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["run", "Formation-Free-v0", "--avoid", "everyone"])


def test_the_cli_says_its_version(capsys):
    from importlib.metadata import version

    from formation_env.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"formation-env {version('formation_env')}"
    assert version("formation_env") == fe.__version__
