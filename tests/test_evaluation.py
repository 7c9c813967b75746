"""The evaluation suite: end to end, resume, the per-player game costs, the statistics."""

import json
import math

import numpy as np
import pytest

import formation_env as fe
from formation_env.cli import main
from formation_env.suite.evaluate import Perturbation, ci95, evaluate, read_rows, summarize

TINY = ["Formation-MovingObstacle-v0", "Formation-Free-v0"]


def _outcomes(summary: str) -> str:
    """The summary without its wall-time table (machine-dependent)."""
    return summary.split("## Wall time")[0]


def test_evaluate_end_to_end_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "suite"
    assert main(["evaluate", "--policies", "nash-nsb-all", "zero", "--scenarios", *TINY, "--seeds", "2",
                 "--out", str(out)]) == 0
    rows = read_rows(out / "episodes.jsonl")
    assert len(rows) == 2 * 2 * 2
    assert {(r["policy"], r["scenario"], r["seed"]) for r in rows} == {
        (p, s, k) for p in ("nash-nsb-all", "zero") for s in TINY for k in (0, 1)}
    for r in rows:
        assert len(r["player_costs"]) == 10 and r["cost_total"] == pytest.approx(sum(r["player_costs"]))
        assert r["timing"]["policy_ms_per_step"] > 0 and r["steps"] == 400
    summary = (out / "summary.md").read_text()
    assert summary in capsys.readouterr().out
    for name in ("nash-nsb-all", "zero", *TINY, "Over all scenarios"):
        assert name in summary
    for sid in TINY:
        assert (out / "figures" / f"{sid}.png").stat().st_size > 10_000
    assert (out / "figures" / "summary.png").stat().st_size > 10_000
    # the reference keeps clear of the moving obstacle; doing nothing does not
    ref = [r for r in rows if r["policy"] == "nash-nsb-all" and r["scenario"] == TINY[0]]
    zero = [r for r in rows if r["policy"] == "zero" and r["scenario"] == TINY[0]]
    assert all(r["obstacle_collisions"] == 0 for r in ref) and any(r["obstacle_collisions"] > 0 for r in zero)


class _Interrupt(Exception):
    pass


def test_a_resumed_run_gives_the_same_table_as_an_uninterrupted_one(tmp_path):
    policies = ["nash", "random"]
    full = evaluate(policies, TINY, [3, 4], tmp_path / "a", figures=False, progress=False)

    calls = {"n": 0}

    def flaky(sc, seed):  # dies building its last episode, as a killed run would (call 1: the up-front build)
        calls["n"] += 1
        if calls["n"] == 5:
            raise _Interrupt
        return fe.make_policy("random", sc, seed)

    with pytest.raises(_Interrupt):
        evaluate({"nash": lambda sc, seed: fe.make_policy("nash", sc, seed), "random": flaky}, TINY, [3, 4],
                 tmp_path / "b", figures=False, progress=False)
    path = tmp_path / "b" / "episodes.jsonl"
    # every task before the killed one was kept (a task: one policy on one scenario, its seeds as one
    # batch; the killed one had two episodes)
    assert len(read_rows(path)) == len(full) - 2
    with path.open("a") as fh:                   # and was killed halfway through writing a row
        fh.write('{"policy": "nash", "scen')
    resumed = evaluate(policies, TINY, [3, 4], tmp_path / "b", figures=False, progress=False)

    def strip(rows):
        return [{k: v for k, v in r.items() if k != "timing"} for r in rows]

    assert strip(resumed) == strip(full)
    assert len(read_rows(path)) == len(full)
    tables = [_outcomes((tmp_path / d / "summary.md").read_text()) for d in "ab"]
    assert tables[0] == tables[1]


def test_a_suite_folder_refuses_another_perturbation(tmp_path):
    pol = ["zero"]
    evaluate(pol, TINY[1:], [0], tmp_path, figures=False, progress=False)
    with pytest.raises(ValueError, match="another suite"):
        evaluate(pol, TINY[1:], [0], tmp_path, perturbation=Perturbation(position=0.3), figures=False,
                 progress=False)


def test_bad_suite_input_is_named(tmp_path, capsys):
    assert main(["evaluate", "--policies", "nash-nsb-al", "--out", str(tmp_path)]) == 2
    assert "did you mean 'nash-nsb-all'" in capsys.readouterr().err.lower()
    assert main(["evaluate", "--policies", "zero", "--scenarios", "Formation-Nope-v0", "--out", str(tmp_path)]) == 2
    assert main(["evaluate", "--policies", "zero", "--seeds", "0", "--out", str(tmp_path)]) == 2


def test_player_costs_against_a_hand_computation():
    # two vehicles, one edge of weight 2, the leader tracks with weight g, control weight r
    f = fe.Formation([[0.0, 0.0], [0.0, -1.0]], [(0, 1)], running_weights=[2.0])
    g, r, dt = 3.0, 0.5, 0.1
    sc = fe.Scenario(id="Formation-HandCost-v0", formation=f, reference=fe.StraightLine((0.0, 0.0), (1.0, 0.0)),
                     duration=2.0, dt=dt, leader_weight=g, control_weight=r)
    accel = np.array([[0.3, -0.2], [-0.1, 0.4]])             # held for the whole episode
    res = fe.simulate(sc, lambda state: accel[None], seed=0)
    want = np.zeros(2)
    for k in range(len(res.t) - 1):
        ep, ev = res.p[k] - res.p_d[k], res.v[k] - res.v_d[k]
        edge = 2.0 * (np.sum((ep[1] - ep[0]) ** 2) + np.sum((ev[1] - ev[0]) ** 2))
        want[0] += dt * (edge + g * (ep[0] @ ep[0] + ev[0] @ ev[0]) + r * accel[0] @ accel[0])
        want[1] += dt * (edge + r * accel[1] @ accel[1])
    np.testing.assert_allclose(res.player_costs, want, rtol=1e-12)
    # and through the game's own matrices G_i (a second route): e^T G_i e per step
    _, _, _, G, _ = fe.FormationGame(f, 10.0, leader_weight=g, control_weight=r).full_matrices()
    z = np.stack([res.p - res.p_d, res.v - res.v_d], axis=2).reshape(len(res.t), -1)[:-1]
    via_G = [dt * (np.einsum("ki,ij,kj->", z, G[i], z) + len(z) * r * accel[i] @ accel[i]) for i in range(2)]
    np.testing.assert_allclose(res.player_costs, via_G, rtol=1e-10)


def test_ci95_against_the_closed_form():
    mean, half = ci95([1.0, 2.0, 3.0, 4.0])
    assert mean == 2.5
    assert half == pytest.approx(3.182446305284263 * math.sqrt(5 / 3) / 2, rel=1e-12)   # t_{0.975,3} s / sqrt(n)
    assert math.isnan(ci95([1.0])[1])


def test_summary_counts_and_marks_infinite_values():
    base = {"obstacle_collisions": 0, "vehicle_collisions": 0, "min_obstacle_clearance": 0.5,
            "formation_error_rms": 0.1, "tracking_error_rms": 0.1, "formation_error_final": 0.0,
            "cost_total": 10.0, "policy_ms_per_step": 1.0}
    rows = [dict(base, policy="a", scenario="S", seed=0, recovery_time=2.0),
            dict(base, policy="a", scenario="S", seed=1, recovery_time=math.inf, obstacle_collisions=2)]
    text = summarize(rows)
    line = next(x for x in text.splitlines() if x.startswith("| a |"))
    assert "| 50% |" in line and "| 1 ± 13 |" in line and "| 2 (1/2) |" in line
    rows.append(dict(base, policy="b", scenario="S", seed=0, recovery_time=1.0, cost_total=4.0))
    matrix = next(x for x in summarize(rows).splitlines() if x.startswith("| S |"))
    assert matrix == "| S | 50% · 10 ± 0 | 100% · 4 |"     # scenario by policy: share · mean ± CI


def test_perturbation_stays_in_its_documented_ranges():
    base = fe.get_scenario("Formation-AppearingBigObstacle-v0")
    pert = Perturbation()
    a, b = pert.apply(base, 5), pert.apply(base, 5)
    c = pert.apply(base, 6)
    assert a.obstacles[0].center.tolist() == b.obstacles[0].center.tolist()          # deterministic
    assert a.obstacles[0].center.tolist() != c.obstacles[0].center.tolist()
    for seed in range(30):
        s = pert.apply(base, seed)
        o, o0 = s.obstacles[0], base.obstacles[0]
        assert np.all(np.abs(o.center - o0.center) <= pert.obstacle_shift)
        assert abs(o.radius / o0.radius - 1) <= pert.radius_scale
        assert abs(o.appear_time - o0.appear_time) <= pert.appear_shift and o.appear_time >= 0.1
        assert s.init_noise == pert.position
    with pytest.raises(ValueError, match="radius_scale"):
        Perturbation(radius_scale=1.5)


def test_rows_are_plain_json(tmp_path):
    evaluate(["zero"], ["Formation-Free-v0"], [0], tmp_path, figures=False, progress=False)
    line = (tmp_path / "episodes.jsonl").read_text().splitlines()[0]
    row = json.loads(line)
    assert row["min_obstacle_clearance"] == math.inf     # written as Infinity: nothing there


def test_a_resume_refuses_a_label_whose_policy_changed_its_settings(tmp_path):
    out = tmp_path / "suite"
    ref = fe.NASH_NSB_PRESETS["nash-nsb-all"]
    switched = dict(ref=lambda sc, seed: fe.NashNSBBCPolicy(sc, params=ref, nsb=fe.NSBParams(activation="switched")))
    rows = evaluate(switched, TINY[:1], [0], out, figures=False, progress=False)
    assert "activation='switched'" in rows[0]["policy_settings"]
    # the same label, now the smooth default: the old rows must not be taken for it
    smooth = dict(ref=lambda sc, seed: fe.NashNSBBCPolicy(sc, params=ref))
    with pytest.raises(ValueError, match="other settings") as err:
        evaluate(smooth, TINY[:1], [0, 1], out, figures=False, progress=False)
    assert "then:" in str(err.value) and "activation='smooth'" in str(err.value)
    assert len(read_rows(out / "episodes.jsonl")) == 1                   # nothing was added
    # the same settings resume, and rows of older suites (no settings recorded) are taken as they are
    assert len(evaluate(switched, TINY[:1], [0, 1], out, figures=False, progress=False)) == 2
    legacy = tmp_path / "legacy"
    evaluate(["zero"], TINY[:1], [0], legacy, figures=False, progress=False)
    path = legacy / "episodes.jsonl"
    path.write_text("".join(json.dumps({k: v for k, v in r.items() if k != "policy_settings"}) + "\n"
                            for r in read_rows(path)))
    assert len(evaluate(["zero"], TINY[:1], [0, 1], legacy, figures=False, progress=False)) == 2


def test_a_policy_that_cannot_be_built_fails_before_any_episode(tmp_path, capsys, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_daqp(name, *args, **kwargs):      # the base install: no baselines extra
        if name == "daqp":
            raise ImportError("No module named 'daqp'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_daqp)
    assert main(["evaluate", "--policies", "zero", "nash-cbf", "--scenarios", TINY[0], "--seeds", "2",
                 "--out", str(tmp_path), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "policy 'nash-cbf' cannot be built" in err and "bash scripts/setup.sh baselines" in err
    assert not (tmp_path / "episodes.jsonl").exists() or not read_rows(tmp_path / "episodes.jsonl")
    assert main(["evaluate", "--policies", f"m=sb3:{tmp_path / 'nope' / 'model.zip'}", "--scenarios", TINY[0],
                 "--seeds", "1", "--out", str(tmp_path / "b"), "--no-figures"]) == 2


def test_a_resume_refuses_a_scenario_changed_under_its_id(tmp_path, monkeypatch):
    import formation_env.scenarios.registry as registry

    sid = "Formation-StaticObstacle-v0"
    evaluate(["zero"], [sid], [0], tmp_path, figures=False, progress=False)
    assert json.loads((tmp_path / "suite.json").read_text())["scenarios"][sid]
    monkeypatch.setitem(registry._REGISTRY, sid, fe.get_scenario(sid, u_max=5.0))   # the same ID, another task
    with pytest.raises(fe.InvalidArgumentError, match="changed since under the same ID"):
        evaluate(["zero"], [sid], [0, 1], tmp_path, figures=False, progress=False)
    monkeypatch.undo()
    assert len(evaluate(["zero"], [sid], [0, 1], tmp_path, figures=False, progress=False)) == 2
