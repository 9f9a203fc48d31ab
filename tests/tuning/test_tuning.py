"""GA/PSO tuning of the LQR weights: objectives against ODE integration, search, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.optimize
from _helpers import settling_from_samples

from dipcontrol.control.presets import PAPER_X0
from dipcontrol.control.state_feedback import LQR
from dipcontrol.errors import ConfigError
from dipcontrol.io.controller_spec import build_controller
from dipcontrol.io.scenario import read_toml
from dipcontrol.sim import simulate
from dipcontrol.tuning.objectives import FAILED, INFEASIBLE, Objective
from dipcontrol.tuning.search import SearchSpace, nonlinear_check, paper_weights_status, tune

X_REF = np.array([0.1, 0, 0, 0, 0, 0])
PAPER_PSO = ([1e4, 1, 1, 1, 9060, 1], 1e-3)  # Table V
PAPER_GA = ([6058.7, 1, 3531.4, 1, 6071.6, 1], 0.034)
CANDIDATES = [PAPER_PSO, PAPER_GA, ([1.0] * 6, 1.0), ([300, 1, 50, 1, 2000, 1], 0.2)]


def _weights(candidates):
    return (
        np.array([q for q, _ in candidates], dtype=float),
        np.array([r for _, r in candidates], dtype=float),
    )


@pytest.fixture(scope="module")
def ode_runs(paper_linear):
    """Tight DOP853 runs of the linear closed loop, integrals as extra ODE states."""
    return [
        simulate(
            paper_linear,
            LQR(paper_linear, q, r, x_ref=X_REF),
            PAPER_X0,
            30.0,
            rtol=1e-12,
            atol=1e-14,
            dt_out=1e-3,
        )
        for q, r in CANDIDATES
    ]


@pytest.mark.slow
def test_linear_j_optim_and_quadratic_match_ode(ode_runs):
    Q, R = _weights(CANDIDATES)
    j = Objective("j_optim")(Q, R)
    quad = Objective("quadratic")(Q, R)
    effort = np.array([0.5 * r * run.integrals["effort"] for run, r in zip(ode_runs, R, strict=True)])
    itse = np.array([run.integrals["itse"] for run in ode_runs])
    np.testing.assert_allclose(j.terms["effort"], effort, rtol=1e-8)
    np.testing.assert_allclose(j.terms["itse"], itse, rtol=1e-8)
    np.testing.assert_allclose(j.value, effort + itse, rtol=1e-8)
    np.testing.assert_allclose(quad.value, [run.integrals["quadratic"] for run in ode_runs], rtol=1e-8)
    assert not j.failed.any() and (j.violation == 0).all()


def test_linear_response_matches_ode_samples(ode_runs):
    Q, R = _weights(CANDIDATES)
    s = Objective("settling", u_max=1e6)(Q, R)
    for i, run in enumerate(ode_runs):
        early = run.t <= 10.0 + 1e-12
        assert s.terms["settling_time"][i] == pytest.approx(
            settling_from_samples(run.t, run.x, X_REF, 10.0).max(), abs=1e-6
        )
        assert s.terms["max_angle"][i] == pytest.approx(np.abs(run.x[early][:, [2, 4]]).max(), rel=1e-8)
        assert s.terms["max_abs_u"][i] == pytest.approx(np.abs(run.u[early]).max(), rel=1e-8)
    # Q = I, R = 1 has not settled the cart by 10 s (the ODE run says 10.5 s).
    assert s.terms["settling_time"][2] == 10.0 and s.value[2] == 10.0


def test_constraints_rank_feasible_first(ode_runs):
    Q, R = _weights(CANDIDATES)
    s = Objective("j_optim", requirements=True, u_max=150.0)(Q, R)
    peak_u = [np.abs(run.u).max() for run in ode_runs]
    assert peak_u[0] > 150 > peak_u[1]  # paper PSO weights push with ~700 N at t = 0
    assert s.value[0] == pytest.approx(INFEASIBLE + peak_u[0] / 150 - 1, rel=1e-9)
    assert s.value[1] < INFEASIBLE  # GA weights: settle < 3 s, < 20 deg, < 150 N
    assert s.value[2] > INFEASIBLE  # Q = I does not settle in 3 s


def test_failed_candidates_never_raise():
    Q = np.array([[np.nan] + [1] * 5, [np.inf] + [1] * 5, [1] * 6, [1] * 6, [1] * 6, [1e300] * 6, [1] * 6])
    R = np.array([1.0, 1.0, 0.0, -1.0, np.nan, 1.0, 1.0])
    for obj in (Objective("j_optim"), Objective("settling", requirements=True)):
        s = obj(Q, R)
        assert np.isfinite(s.value).all()
        assert s.failed[:5].all() and (s.value[:5] == FAILED).all()
        alone = obj(Q[-1:], R[-1:]).value[0]
        assert s.value[-1] == alone and not s.failed[-1]


def test_a_search_without_feasible_candidates_completes():
    res = tune("pso", population=6, generations=2, u_max=1e-3)  # no LQR stays under 1 mN
    assert not res.feasible and res.history[-1, 1] > INFEASIBLE
    res = tune("ga", population=6, generations=2, u_max=1e-3, plant="nonlinear")
    assert res.nonlinear_status == "fell" and res.history[-1, 1] == FAILED


def test_nonlinear_falls_are_penalised_not_raised():
    Q, R = _weights([PAPER_PSO, ([22.5, 1, 1, 1, 1, 1], 1e-3)])
    # The paper's PSO gain throws the real (nonlinear) pendulum over: DOP853 agrees.
    assert nonlinear_check(*PAPER_PSO)[0] == "fell"
    s = Objective(plant="nonlinear")(Q, R)
    assert s.failed[0] and s.value[0] == FAILED and not s.failed[1]
    req = Objective(plant="nonlinear", requirements=True)(Q, R)
    assert INFEASIBLE < req.value[0] < FAILED  # passed 20 deg: a miss, ranked above failures
    far = Objective(plant="nonlinear", x0=[0, 0, 1.4, 0, 1.4, 0])(Q, R)
    assert far.failed.all() and (far.value == FAILED).all()


def test_nonlinear_objective_matches_fixed_step_simulate(paper_plant, paper_linear):
    q, r = [22.5, 1, 1, 1, 1, 1], 1e-3
    s = Objective("settling", plant="nonlinear", u_max=40.0)(*_weights([(q, r)]))
    j = Objective("j_optim", plant="nonlinear", u_max=40.0)(*_weights([(q, r)]))
    run = simulate(
        paper_plant,
        LQR(paper_linear, q, r, x_ref=X_REF),
        PAPER_X0,
        10.0,
        u_max=40.0,
        method="rk4",
        dt=1e-3,
        dt_out=1e-3,
    )  # same RK4 with ZOH
    expected = 0.5 * r * run.integrals["effort"] + run.integrals["itse"]
    assert j.value[0] == pytest.approx(expected, rel=1e-7)
    assert j.terms["max_abs_u"][0] == 40.0  # saturated
    assert s.value[0] == pytest.approx(settling_from_samples(run.t, run.x, X_REF, 10.0).max(), abs=1e-6)


@pytest.fixture(scope="module")
def full_pso():
    return tune("pso", population=100, generations=50, seed=0)


def test_pso_full_budget_beats_the_paper_and_sits_on_the_bounds(full_pso):
    paper = Objective()(*_weights([PAPER_PSO, PAPER_GA])).value
    assert full_pso.value <= paper.min()
    # The optimum has R and Q33, Q55 on their lower bounds: absorbing walls reach them.
    assert full_pso.R == 1e-3 and full_pso.Q[2] == 1.0 and full_pso.Q[4] == 1.0
    # An independent bounded local optimiser from several starts does no better.
    space, obj = SearchSpace(), Objective()
    lo, hi = space.bounds()

    def f(y):
        return obj(*space.weights(y[None])).value[0]

    starts = lo + (hi - lo) * np.array([[0.5, 0.5, 0.5, 0.5], [0.2, 0.8, 0.1, 0.3], [0.9, 0.1, 0.9, 0.1]])
    local = min(
        scipy.optimize.minimize(f, y0, method="L-BFGS-B", bounds=list(zip(lo, hi, strict=True))).fun
        for y0 in starts
    )
    assert full_pso.value <= local * (1 + 1e-9)
    assert full_pso.evaluations == 5000 and full_pso.generations == 50
    assert full_pso.nonlinear_status == "stabilized"
    best = full_pso.history[:, 1]
    assert (np.diff(best) <= 0).all() and best[-1] == full_pso.value


@pytest.mark.slow
def test_ga_full_budget_beats_the_paper(full_pso):
    ga = tune("ga", population=100, generations=50, seed=0)
    paper = Objective()(*_weights([PAPER_PSO, PAPER_GA])).value
    assert ga.value <= paper.min()
    assert ga.value == pytest.approx(full_pso.value, rel=1e-6)  # the gap to PSO is ~1e-7


@pytest.mark.parametrize("method", ["pso", "ga"])
def test_same_seed_same_result(method):
    a, b = (tune(method, population=20, generations=8, seed=3) for _ in range(2))
    np.testing.assert_array_equal(a.history, b.history)
    np.testing.assert_array_equal(a.Q, b.Q)
    assert a.R == b.R
    c = tune(method, population=20, generations=8, seed=4)
    assert not np.array_equal(a.history, c.history)


def test_nonlinear_tuning_stabilises_the_nonlinear_plant():
    res = tune("pso", population=16, generations=6, seed=1, plant="nonlinear", requirements=True)
    assert res.feasible and res.value < INFEASIBLE
    assert res.terms["settling_time"] < 3.0
    assert res.nonlinear_status == "stabilized"
    assert res.metrics["signals"]["theta1"]["requirements"]["|angle| <= 20 deg"]


class _FakeClock:
    """A ``time`` stand-in whose ``perf_counter`` moves 1 ms per reading, plus what ``advance`` adds."""

    def __init__(self):
        self.now = 0.0

    def perf_counter(self):
        self.now += 1e-3
        return self.now

    def advance(self, seconds):
        self.now += seconds


def test_seconds_is_the_search_and_check_seconds_the_checks(monkeypatch):
    """Which clock readings each duration spans, on a fake clock: no wall time is asserted."""
    import dipcontrol.tuning.search as search

    clock = _FakeClock()
    real_check = search.nonlinear_check
    check_span = []

    def slow_check(*args, **kwargs):
        start = clock.now
        clock.advance(100.0)  # a check that "takes" 100 fake units
        check_span.append(clock.now - start)
        return real_check(*args, **kwargs)

    monkeypatch.setattr(search, "time", clock)
    monkeypatch.setattr(search, "nonlinear_check", slow_check)
    t0 = clock.perf_counter()
    res = tune("pso", population=4, generations=2, seed=0)
    total = clock.perf_counter() - t0
    # durations against the fake clock's own spans (no wall time): the check's span is in
    # check_seconds and not in seconds, and both fit in the whole call's span
    (span,) = check_span
    assert res.check_seconds >= span > res.seconds > 0
    assert res.seconds + res.check_seconds <= total
    d = res.to_dict()
    assert (d["seconds"], d["check_seconds"]) == (res.seconds, res.check_seconds)


def test_stopping_rules_and_progress():
    seen = []
    res = tune("pso", population=30, generations=500, tol=1e-9, progress=seen.append)
    assert res.stop_reason == "tolerance" and res.generations < 500
    best = res.history[:, 1]
    assert best[-11] - best[-1] <= 1e-9 * best[-1]
    assert [p.generation for p in seen] == list(range(1, res.generations + 1))
    assert seen[-1].evaluations == res.evaluations == 30 * res.generations
    # a limit below any generation's duration stops after the first one
    timed = tune("pso", population=30, generations=100_000, time_limit=1e-9)
    assert timed.stop_reason == "time_limit" and timed.generations < 100_000
    assert timed.generations == 1 and timed.evaluations == 30


def test_spaces_and_scaling():
    res = tune(
        "pso",
        population=12,
        generations=3,
        space="diagonal",
        scaling="linear",
        lower=[1] * 6 + [0.1],
        upper=[100] * 6 + [10],
    )
    assert res.Q.shape == (6,) and res.Q.min() >= 1 and res.Q.max() <= 100 and res.R >= 0.1
    Q, R = SearchSpace("diagonal", "linear").weights([[1, 2, 3, 4, 5, 6, 0.5]])
    np.testing.assert_array_equal(Q, [[1, 2, 3, 4, 5, 6]])
    assert R[0] == 0.5
    Q, R = SearchSpace().weights([[4, 0, 2, -3]])
    np.testing.assert_array_equal(Q, [[1e4, 1, 1, 1, 100, 1]])
    assert R[0] == 1e-3


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"population": 1}, "population must be a whole number >= 2"),
        ({"generations": 0}, "generations must be a whole number >= 1"),
        ({"method": "de"}, "unknown method 'de'"),
        ({"objective": "ise"}, "unknown objective 'ise'"),
        ({"plant": "real"}, "unknown plant 'real'"),
        ({"space": "full"}, "unknown space 'full'"),
        ({"lower": [10, 1, 1, 1e-3], "upper": [1, 1e4, 1e4, 10]}, "lower bound 10 > upper bound 1"),
        ({"lower": [1, 1, 1]}, "need 4 finite numbers"),
        ({"lower": [0, 1, 1, 1e-3]}, "log scaling needs bounds > 0"),
        ({"u_max": -5.0}, "u_max must be > 0"),
        ({"time_limit": 0}, "time_limit must be > 0 s"),
        (
            {
                "space": "diagonal",
                "scaling": "linear",
                "lower": [0] * 6 + [1e-3],
                "upper": [0] * 6 + [10],
                "population": 4,
                "generations": 2,
            },
            "admit no LQR design",
        ),  # Q = 0: every candidate fails, the search itself does not
    ],
)
def test_bad_input_raises_config_error(kwargs, match):
    with pytest.raises(ConfigError, match=match) as info:
        tune(**kwargs)
    assert "\n" not in str(info.value)


def test_paper_weights_on_the_nonlinear_plant():
    assert paper_weights_status() == {"paper-ga": "stabilized", "paper-pso": "fell"}


# --- command line ---------------------------------------------------------------------


@pytest.mark.slow
def test_cli_json_files_and_round_trip(tune_cli, capsys, tmp_path, paper_linear):
    out_dir = tmp_path / "tuned"
    code, out, err = tune_cli(
        capsys, "--method", "pso", "--population", "12", "--generations", "4", "--json", "--out", str(out_dir)
    )
    assert code == 0 and "generation 4/4" in err
    d = json.loads(out)
    assert list(d)[:9] == [
        "method",
        "seed",
        "Q",
        "R",
        "K",
        "objective",
        "evaluations",
        "seconds",
        "nonlinear_status",
    ]
    assert d["method"] == "pso" and d["seed"] == 0 and len(d["Q"]) == 6 and d["evaluations"] == 48
    assert d["paper_weights_nonlinear_status"] == {"paper-ga": "stabilized", "paper-pso": "fell"}
    assert sorted(p.name for p in out_dir.iterdir()) == [
        "convergence.png",
        "history.csv",
        "inputs.toml",
        "report.html",
        "result.json",
        "tuned.toml",
    ]
    spec = read_toml(out_dir / "tuned.toml", "controller file")
    ctrl = build_controller(spec["controller"], paper_linear, x_ref=X_REF)
    np.testing.assert_allclose(ctrl.K, d["K"], rtol=1e-8)  # SciPy CARE vs the batched one
    history = np.loadtxt(out_dir / "history.csv", delimiter=",", skiprows=1)
    assert history.shape == (4, 2) and history[-1, 1] == d["objective"]["value"]
    assert json.loads((out_dir / "result.json").read_text())["Q"] == d["Q"]
    code, _, err = tune_cli(
        capsys, "--method", "ga", "--population", "4", "--generations", "1", "--out", str(out_dir)
    )
    assert code == 2 and "not empty" in err
    code, out, _ = tune_cli(
        capsys, "--method", "ga", "--population", "4", "--generations", "1", "--out", str(out_dir), "--force"
    )
    assert code == 0 and "best Q = diag(" in out and "paper-pso fell" in out


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--method", "pso", "--population", "1"], "population must be a whole number >= 2"),
        (["--method", "pso", "--generations", "0"], "generations must be a whole number >= 1"),
        (["--method", "sa"], "unknown method 'sa'"),
        (["--method", "pso", "--objective", "ise"], "unknown objective 'ise'"),
        (
            ["--method", "pso", "--lb", "10", "1", "1", "0.001", "--ub", "1", "1e4", "1e4", "10"],
            "lower bound 10 > upper bound 1",
        ),
    ],
)
def test_cli_bad_input_exit_2_one_line(tune_cli, capsys, tmp_path, args, match):
    out_dir = tmp_path / "never"
    code, out, err = tune_cli(capsys, *args, "--out", str(out_dir))
    assert code == 2 and out == ""
    assert err.startswith("error: ") and err.count("\n") == 1 and match in err
    assert not out_dir.exists()
