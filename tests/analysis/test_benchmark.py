"""The robustness benchmark: the suite, the scorer against hand-computed cases, the two paths."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _helpers import ROOT, batch_keywords

from dipcontrol.analysis import benchmark as bm
from dipcontrol.analysis.benchmark_runs import exact_verdicts, run_batch, run_cases
from dipcontrol.cli import main
from dipcontrol.control.presets import controller_preset
from dipcontrol.control.state_feedback import StateFeedback
from dipcontrol.errors import ConfigError
from dipcontrol.model.params import Link, Params
from dipcontrol.model.plant import DoublePendulumCart

PARAMS = Params.preset("habib-ayankoso")


@pytest.fixture(scope="module")
def lqr():
    return controller_preset("report", DoublePendulumCart(PARAMS).linearize())


def _cases(criterion, levels, reps=1):
    return [
        bm.Case(i, criterion, "p", float(lv), r)
        for i, (lv, r) in enumerate((lv, r) for lv in levels for r in range(reps))
    ]


def test_suite_counts_seeds_and_reduced_suite_keep_the_full_suites_seeds():
    cases = bm.suite_cases()
    # 11 parameters x 21 + 2 x 21 x 10 noise + 21 + 21 + 50 pushes
    assert len(cases) == 231 + 420 + 21 + 21 + 50 == 743
    assert [c.seed for c in cases] == list(range(743))
    counts = {crit: sum(c.criterion == crit for c in cases) for crit in bm.CRITERIA}
    assert counts == {
        "model": 231,
        "sensor_noise": 210,
        "force_noise": 210,
        "response": 21,
        "delay": 21,
        "pushes": 50,
    }
    small = bm.reduced_cases(3, 2, 4)
    by_index = {c.index: c for c in cases}
    assert all(by_index[c.index] == c for c in small)
    assert len(small) == 11 * 3 + 2 * 3 * 2 + 3 + 3 + 4
    assert {c.level for c in small if c.criterion == "delay"} == {0.0, 0.02, 0.04}


def test_push_profiles_follow_their_rules():
    for seed in range(60):
        for task in bm.TASKS:
            p = bm.push_profile(seed, task)
            assert 2 <= len(p) <= 3 and len(set(p[:, 2])) == 1
            lo, hi = bm.PUSH_WINDOW[task]
            assert np.all(p[:, 0] >= lo) and np.all(p[:, 1] <= hi + 0.1)
            assert np.all(np.round((p[:, 1] - p[:, 0]) / 0.01) >= 5) and np.all(
                p[:, 1] - p[:, 0] <= 0.1 + 1e-12
            )
            assert np.all(np.diff(p[:, 0]) >= 0.5 - 1e-12)
            scale = bm.U_MAX * (bm.LINK_ARM if p[0, 2] > 0 else 1.0)
            assert np.all(np.abs(p[:, 3]) >= 0.1 * scale - 1e-12) and np.all(
                np.abs(p[:, 3]) <= 0.3 * scale + 1e-12
            )
    assert np.array_equal(bm.push_profile(7, "balance"), bm.push_profile(7, "balance"))


def test_success_box_edges_are_inside_and_angles_wrap():
    edge = np.array([0.1, 0.5, 0.1, 1.0, -0.1, -1.0])
    assert bm.in_success_box(edge)
    for j, step in enumerate((1e-12, 1e-12, 1e-12, 1e-12, -1e-12, -1e-12)):
        out = edge.copy()
        out[j] += step
        assert not bm.in_success_box(out), j
    wound = np.array([0.0, 0.0, 2 * np.pi + 0.05, 0.0, -4 * np.pi, 0.0])
    assert bm.in_success_box(wound)
    assert not bm.in_success_box(np.array([0.0, 0.0, np.pi, 0.0, 0.0, 0.0]))


def test_a_noise_level_passes_only_with_more_than_half_of_its_repetitions():
    cases = _cases("sensor_noise", [0.0, 0.5, 1.0], reps=10)
    passed = np.zeros(30, dtype=bool)
    passed[0:10] = True  # level 0: 10 of 10
    passed[10:15] = True  # level 0.5: exactly 5 of 10, does not pass
    passed[20:26] = True  # level 1.0: 6 of 10, passes
    assert bm.criterion_scores(cases, passed) == {"sensor_noise": pytest.approx(2 / 3)}
    passed[15] = True  # level 0.5 now 6 of 10
    assert bm.criterion_scores(cases, passed)["sensor_noise"] == 1.0


def test_scores_of_hand_made_verdicts():
    cases = _cases("model", range(4)) + [bm.Case(10 + i, "delay", "d", i * 0.01, 0) for i in range(5)]
    passed = [True, False, False, True, True, True, True, False, False]
    scores = bm.criterion_scores(cases, passed)
    assert scores == {"model": 0.5, "delay": 0.6}
    # four criteria absent: they count 0 in the mean of six
    assert bm.robustness_score(scores) == pytest.approx(1.1 / 6)
    levels = bm.level_scores(cases, passed)
    assert levels == {}  # hand-made parameter names are no rows of SUITE
    with pytest.raises(Exception, match="verdicts"):
        bm.criterion_scores(cases, passed[:-1])


def test_performance_score_against_hand_values():
    zero = dict.fromkeys(bm.COSTS, 0.0)
    assert bm.performance_score("swingup", True, zero) == 1.0
    assert bm.performance_score("swingup", False, zero) == 0.0
    norm = bm.NORMALISATIONS["balance"]
    costs = {**zero, "time": norm["time"]}  # tanh(pi) for one cost of five
    assert bm.performance_score("balance", True, costs) == pytest.approx(1 - np.tanh(np.pi) / 5)
    t = np.linspace(0, 1, 101)
    x = np.zeros((101, 6))
    x[:, 1] = 2.0  # cart at 2 m/s (outside the box's 0.5 m/s)
    u = np.full(101, 3.0)
    c = bm.performance_costs("swingup", t, x, u, bm.start_state("swingup"))
    assert c["energy"] == pytest.approx(6.0) and c["force_cost"] == pytest.approx(9.0)
    assert c["velocity_cost"] == pytest.approx(4.0) and c["smoothness"] == 0.0
    assert c["time"] == 1.0  # still outside at the end


@pytest.mark.parametrize("task", ["swingup", "balance"])
def test_a_controller_that_never_catches_scores_zero(task):
    """Zero gain: the passive plant hangs (swingup) or falls from its tilt (balance) in every case."""
    passive = StateFeedback(K=np.zeros(6), x_ref=np.zeros(6), name="passive")
    cases = bm.suite_cases()
    units = run_cases(passive, cases, task, PARAMS)
    passed = np.concatenate([u.passed for u in units])
    scores = bm.criterion_scores(cases, passed)
    assert scores == dict.fromkeys(bm.CRITERIA, 0.0)
    assert bm.robustness_score(scores) == 0.0


def _sample():
    """Cases of every criterion, with passing and failing verdicts for the report LQR."""
    cases = bm.suite_cases()
    model, noise, force, rest = (
        [0, 20, 63, 140, 230],
        [231 + 30, 231 + 200],
        [441 + 201],
        [651, 671, 681, 692],
    )
    pick = model + noise + force + rest + [693, 694, 695, 701]
    return [cases[i] for i in pick]


@pytest.mark.slow
def test_batch_and_exact_loops_give_the_same_verdicts(lqr):
    sample = _sample()
    assert {c.criterion for c in sample} == set(bm.CRITERIA)
    targets = {int(bm.push_profile(c.seed, "balance")[0, 2]) for c in sample if c.criterion == "pushes"}
    assert targets == {0, 1, 2}  # the cart and both links
    batch = run_batch(lqr, sample, "balance", PARAMS)
    exact = exact_verdicts(lqr, sample, "balance", PARAMS)
    assert batch.passed.any() and not batch.passed.all()
    assert list(batch.passed) == list(exact.passed)
    # the noise-free cases end within integration error of each other (RK4 at 1 ms, same holds)
    quiet = [i for i, c in enumerate(sample) if c.criterion not in ("sensor_noise",) and batch.passed[i]]
    np.testing.assert_allclose(batch.x_final[quiet], exact.x_final[quiet], atol=1e-6)


def test_cli_benchmark_and_leaderboard(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    for name, out in (("report", a), ("paper-q1", b)):
        argv = f"benchmark --task balance --controller {name} --reduced 2 2 2 --out {out}".split()
        assert main(argv) == 0
    doc = json.loads((a / "benchmark.json").read_text())
    assert doc["kind"] == "benchmark" and doc["suite"]["cases"] == len(bm.reduced_cases(2, 2, 2))
    assert {c["seed"] for c in doc["cases"]} == {c.index for c in bm.reduced_cases(2, 2, 2)}
    assert doc["command"].startswith("dipcontrol benchmark --task balance")
    assert (a / "report.html").is_file() and (a / "scores.png").is_file() and (a / "cases.csv").is_file()
    assert "robustness score" in (a / "report.html").read_text()
    board = tmp_path / "board"
    capsys.readouterr()
    assert main(["leaderboard", str(a), str(b), "--out", str(board)]) == 0
    lines = (board / "leaderboard.csv").read_text().splitlines()
    assert lines[0].startswith("rank,task,controller,robustness")
    scores = [float(line.split(",")[3]) for line in lines[1:]]
    assert scores == sorted(scores, reverse=True) and len(scores) == 2
    assert "## balance, 36 cases" in (board / "leaderboard.md").read_text()


def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["benchmark", "--task", "swingup", "--controller", "report", "--out", str(out)]) == 2
    assert main(["benchmark", "--task", "balance", "--T", "2", "--out", str(out)]) == 2
    assert main(["leaderboard", str(tmp_path), "--out", str(out)]) == 2
    assert main(["benchmark", "--task", "swingup", "--estimator-delay", "0.02", "--out", str(out)]) == 2
    assert not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert "belong to --estimator ekf" in err[-1]
    assert len(err) == 4 and all(line.startswith("error: ") for line in err)


def test_kernel_effects_off_give_the_plain_rows_bit_for_bit(lqr):
    """k = 1, zero force noise and zero-size pushes take the block kernel's new branches and
    change nothing; a pulse of force on the cart is the same as a pulse of the same force in u."""
    from dipcontrol.sim.batch import simulate_batch

    law = lqr.linear_law()
    x0 = bm.start_state("balance")
    common = {
        "t_final": 3.0,
        "u_max": 20.0,
        "x_max": 0.5,
        "fall_angle": np.inf,
        "sample_time": 0.002,
        "law": law,
    }
    plain = simulate_batch(**batch_keywords(params=PARAMS, x0=x0, delay=0.004, **common))
    n_samples = 1500
    off = simulate_batch(
        **batch_keywords(
            params=PARAMS,
            x0=x0,
            delay=0.004,
            response=1.0,
            force_noise=np.zeros(n_samples),
            pushes=np.array([[1.0, 1.1, 1.0, 0.0], [1.5, 1.6, 0.0, 0.0]]),
            **common,
        )
    )
    np.testing.assert_array_equal(plain.x_final, off.x_final)
    np.testing.assert_array_equal(plain.effort, off.effort)
    # without saturation a cart push is the same force as noise on the command on the same
    # samples (t = 1.002 ... 1.050 s); the push does not count in the actuator's effort
    free = {**common, "u_max": None}
    pushed = simulate_batch(
        **batch_keywords(params=PARAMS, x0=x0, pushes=np.array([[1.0005, 1.0505, 0.0, 4.0]]), **free)
    )
    noise = np.zeros(n_samples)
    noise[501:526] = 4.0
    commanded = simulate_batch(**batch_keywords(params=PARAMS, x0=x0, force_noise=noise, **free))
    np.testing.assert_allclose(pushed.x_final, commanded.x_final, rtol=0, atol=1e-12)
    assert not np.allclose(
        pushed.x_final, simulate_batch(**batch_keywords(params=PARAMS, x0=x0, **free)).x_final
    )
    assert commanded.effort[0] != pushed.effort[0]  # the noise is in the command, the push is not


def test_the_docs_render_the_suite_table():

    text = (ROOT / "docs" / "benchmark.md").read_text(encoding="utf-8")
    for row in bm.suite_table():
        cells = (row[k] for k in ("criterion", "parameter", "levels", "repetitions", "cases"))
        line = "| " + " | ".join(str(c) for c in cells) + " |"
        assert line in text, line
    assert sum(r["cases"] for r in bm.suite_table()) == len(bm.suite_cases())


def test_pushes_on_the_chain_path_match_the_double_and_a_numpy_rk4(monkeypatch):
    """Pushes on links: the double's generated path equals the chain's closed form (N = 2), and a
    triple's pushes on the cart and on link 3 equal an RK4 of ``M(q) qdd = F(q, qd, u) + G`` in
    NumPy (G the held generalised forces on [x, theta1, theta2, theta3])."""
    from dipcontrol.model.chain import CartPendulum
    from dipcontrol.sim import batch as batch_module
    from dipcontrol.sim.batch import AffineLaw, BatchEffects, BatchLimits, simulate_batch

    law = controller_preset("report", DoublePendulumCart(PARAMS).linearize()).linear_law()
    x0 = np.tile(bm.start_state("balance"), (3, 1))
    pushes = np.array(
        [
            [[0.2, 0.3, 1.0, 0.4], [0.5, 0.55, 0.0, 3.0]],
            [[0.2, 0.3, 2.0, -0.3], [0.0, 0.0, 0.0, 0.0]],
            [[0.1, 0.4, 2.0, 0.2], [0.3, 0.35, 1.0, -0.5]],
        ]
    )
    kw = {"t_final": 1.5, "sample_time": 0.002, "delay": 0.002, "u_max": 20.0, "pushes": pushes, "law": law}
    fast = simulate_batch(**batch_keywords(params=PARAMS, x0=x0, **kw))
    monkeypatch.setattr(batch_module, "CHAIN_PHYSICS", True)
    general = simulate_batch(**batch_keywords(params=PARAMS, x0=x0, **kw))
    np.testing.assert_array_equal(fast.status, general.status)
    np.testing.assert_allclose(fast.x_final, general.x_final, rtol=0, atol=1e-9)
    assert not np.allclose(
        fast.x_final, simulate_batch(**batch_keywords(params=PARAMS, x0=x0, **{**kw, "pushes": None})).x_final
    )
    monkeypatch.setattr(batch_module, "CHAIN_PHYSICS", False)

    links = tuple(Link(m=0.3 - 0.05 * i, L=0.4, l=0.18, J=0.004, b=0.002 * (i + 1)) for i in range(3))
    triple = Params(M=1.2, g=9.81, b0=0.1, links=links)
    plant = CartPendulum(triple)
    dt, steps = 1e-3, 400
    x = np.zeros(8)
    x[2::2] = [0.01, -0.01, 0.02]
    pulse = np.array([[0.05, 0.15, 3.0, 0.05], [0.1, 0.12, 0.0, 2.0]])
    res = simulate_batch(
        triple,
        AffineLaw(K=np.zeros(8)),
        x,
        steps * dt,
        dt=dt,
        effects=BatchEffects(pushes=pulse),
        limits=BatchLimits(u_max=None, fall_angle=np.inf),
    )
    for step in range(steps):
        t = step * dt
        g = np.zeros(4)
        for t_on, t_off, channel, size in pulse:
            g[int(channel)] += size if t_on <= t < t_off else 0.0

        def f(z, g=g):
            out = np.empty(8)
            out[0::2] = z[1::2]
            out[1::2] = np.linalg.solve(plant.mass_matrix(z[0::2]), plant.forcing(z, 0.0) + g)
            return out

        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        x = x + dt / 6 * (k1 + 2 * (k2 + k3) + f(x + dt * k3))
    np.testing.assert_allclose(res.x_final[0], x, rtol=0, atol=1e-11)
    with pytest.raises(ConfigError, match=r"1\.\.3 \(link\)"):
        simulate_batch(
            triple, AffineLaw(K=np.zeros(8)), x, 0.1, effects=BatchEffects(pushes=[[0.0, 0.1, 4.0, 1.0]])
        )
