"""Multi-objective tuning (``tune --method nsga2``): the front, its files, and independent checks.

The expected values are never computed by the code under test: non-dominance is checked by a
plain double loop over pareto.csv, settling and peak force by ``dipcontrol run`` (DOP853,
continuous feedback; its metrics.json ``band_settling_time`` is the same "band" definition as
the front's, which the batch kernel computes with RK4 and a 1 ms hold) and the region of
attraction by ``dipcontrol analyze roa``.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from dipcontrol.cli import main
from dipcontrol.errors import ConfigError
from dipcontrol.tuning.objectives import Objective
from dipcontrol.tuning.pareto import (
    FRONT_OBJECTIVES,
    FrontObjectives,
    check_pick,
    pareto_front,
    parse_objectives,
)

SMALL = ["--population", "16", "--generations", "4", "--seed", "3"]
#: The course report's weights, Q = I (both settle slowly under 20 N) and two that settle in 3 s.
Q_CANDIDATES = np.array(
    [[10, 1, 100, 50, 1000, 1000], [1] * 6, [100, 1, 100, 1, 100, 1], [10, 1, 1, 1, 1, 1]]
)
R_CANDIDATES = np.array([0.01, 1.0, 0.1, 0.1])


def _read_csv(path):
    with open(path, encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _dominates(a, b):
    return all(x <= y for x, y in zip(a, b, strict=True)) and any(x < y for x, y in zip(a, b, strict=True))


@pytest.fixture(scope="module")
def front(tmp_path_factory):
    out = tmp_path_factory.mktemp("front") / "run"
    assert (
        main(["tune", "--method", "nsga2", "--objectives", "settling,peak_force", *SMALL, "--out", str(out)])
        == 0
    )
    return out


def test_front_scores_are_the_objective_terms_exactly():
    """The same candidates through the front and through the single-objective layer."""
    single = Objective("settling", "nonlinear", u_max=20.0)(Q_CANDIDATES, R_CANDIDATES)
    names = ("settling", "peak_force", "effort", "itse")
    front = FrontObjectives(names, Objective("settling", "nonlinear", u_max=20.0))(Q_CANDIDATES, R_CANDIDATES)
    assert front.feasible.all() and not single.failed.any()
    np.testing.assert_array_equal(front.K, single.K)
    for j, name in enumerate(names):
        term = single.terms[FRONT_OBJECTIVES[name].term]
        np.testing.assert_array_equal(front.values[:, j], term, err_msg=name)
    # the front's effort is int u^2 dt, the J_optim effort term R / 2 times it
    np.testing.assert_allclose(single.terms["effort"], 0.5 * R_CANDIDATES * front.values[:, 2], rtol=1e-15)
    np.testing.assert_array_equal(front.values[:, 0], single.value)  # the settling objective itself


@pytest.mark.slow
def test_front_roa_is_the_objective_roa_exactly():
    """Where the roa objective runs the tilts (settled in 2.99 s), the front scores the same."""
    tilts = np.deg2rad(np.arange(4.0, 40.1, 4.0))
    kw = {"u_max": 20.0, "tilts": tilts, "bisections": 2}
    single = Objective("roa", **kw)(Q_CANDIDATES, R_CANDIDATES)
    front = FrontObjectives(("settling", "roa"), Objective("settling", "nonlinear", **kw))(
        Q_CANDIDATES, R_CANDIDATES
    )
    ran = np.isfinite(single.terms["max_equal_tilt_deg"])
    assert ran.tolist() == [False, False, True, True]  # the slow ones miss the roa objective's 2.99 s
    np.testing.assert_array_equal(front.values[ran, 1], single.terms["max_equal_tilt_deg"][ran])
    assert np.isfinite(front.values[:, 1]).all()  # the front measures every run that completed


def test_front_stops_on_its_time_limit():
    """A tiny limit stops the front after its first generation; said by the reason, not a clock."""
    res = pareto_front(population=4, generations=50, time_limit=1e-9, seed_designs=False)
    assert res.stop_reason == "time_limit" and res.generations == 1 and res.evaluations == 4
    assert res.to_dict()["stop_reason"] == "time_limit"


def test_objectives_and_pick_are_checked():
    assert parse_objectives("settling, roa") == ("settling", "roa")
    for bad in ("settling", "settling,settling", "settling,speed", ""):
        with pytest.raises(ConfigError):
            parse_objectives(bad)
    for bad in (
        Objective("j_optim", "nonlinear"),
        Objective("settling"),
        Objective("settling", "nonlinear", requirements=True),
    ):
        with pytest.raises(ConfigError, match="nonlinear settling run") as info:
            FrontObjectives(("settling", "peak_force"), bad)
        assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="needs a force limit"):
        FrontObjectives(("settling", "roa"))
    assert check_pick("max:roa", ("settling", "roa")) == "max:roa"
    for bad in ("max:peak_force", "middle", "min:"):
        with pytest.raises(ConfigError):
            check_pick(bad, ("settling", "roa"))


@pytest.mark.parametrize(
    "args, match",
    [
        (["--objectives", "settling"], "at least two"),
        (["--objectives", "settling,roa"], "needs a force limit"),
        (["--objectives", "settling,peak_force", "--pick", "max:roa"], "pick must be"),
        (["--objective", "itse"], "--objectives"),
        (["--plant", "linear"], "nonlinear plant"),
    ],
)
def test_bad_input_exit_2_nothing_written(capsys, tmp_path, args, match):
    out = tmp_path / "out"
    code = main(
        ["tune", "--method", "nsga2", *args, "--population", "4", "--generations", "1", "--out", str(out)]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and match in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_every_row_is_non_dominated_and_has_its_columns(front):
    rows = _read_csv(front / "pareto.csv")
    assert rows and list(rows[0]) == ["point", "settling_s", "peak_force_N", "Q", "R", "K"]
    F = [(float(r["settling_s"]), float(r["peak_force_N"])) for r in rows]
    for i, a in enumerate(F):
        assert not any(_dominates(b, a) for j, b in enumerate(F) if j != i), rows[i]["point"]
    for r in rows:
        assert len(json.loads(r["Q"])) == 6 and len(json.loads(r["K"])) == 6 and float(r["R"]) > 0
    assert (front / "pareto.png").stat().st_size > 10_000


def test_paper_designs_against_the_front(front):
    """Every paper LQR design inside the search space (seeded into the search) that stabilises
    is matched or beaten by a point of pareto.csv in both objectives. The designs outside it
    (pole placement, not an LQR of diagonal Q; Q3, whose 1e-3 weights are below the bounds) are
    compared, not assumed: their ``covered`` flag in result.json must equal an independent
    dominance check against the file (pole placement is not covered: a finding, README)."""
    rows = _read_csv(front / "pareto.csv")
    F = np.array([(float(r["settling_s"]), float(r["peak_force_N"])) for r in rows])
    doc = json.loads((front / "result.json").read_text())
    designs = doc["paper_designs"]
    assert designs["paper-q4"]["stabilises"] is False  # they fall (README)
    assert designs["paper-pso"]["stabilises"] is False
    for name, d in designs.items():
        if not d["stabilises"]:
            continue
        v = np.array([d["values"]["settling_s"], d["values"]["peak_force_N"]])
        covered = bool(np.any(np.all(v * (1 + 1e-6) >= F, axis=1)))
        assert covered == d["covered"], name
        if name in doc["seeded_designs"]:
            assert covered, name
    assert {"paper-q1", "paper-q2", "paper-ga"} <= set(doc["seeded_designs"])


def test_a_seeded_run_gives_the_same_front(front, tmp_path):
    again = tmp_path / "again"
    assert (
        main(
            ["tune", "--method", "nsga2", "--objectives", "settling,peak_force", *SMALL, "--out", str(again)]
        )
        == 0
    )
    assert (again / "pareto.csv").read_text() == (front / "pareto.csv").read_text()


@pytest.mark.slow
def test_three_rows_reproduced_by_dipcontrol_run(front, tmp_path):
    rows = _read_csv(front / "pareto.csv")
    picks = np.random.default_rng(0).choice(len(rows), size=min(3, len(rows)), replace=False)
    for i in picks:
        row = rows[i]
        spec = tmp_path / f"point{i}.toml"
        spec.write_text(f'[controller]\ntype = "lqr"\nQ = {row["Q"]}\nR = {row["R"]}\n')
        out = tmp_path / f"run{i}"
        assert (
            main(
                [
                    "run",
                    "--controller-file",
                    str(spec),
                    "--out",
                    str(out),
                    "--no-plots",
                    "--no-animation",
                    "--no-report",
                ]
            )
            == 0
        )
        m = json.loads((out / "metrics.json").read_text())
        settling = max(m["signals"][s]["band_settling_time"] for s in ("cart", "theta1", "theta2"))
        assert settling == pytest.approx(float(row["settling_s"]), rel=0.01)
        assert m["max_abs_u"] == pytest.approx(float(row["peak_force_N"]), rel=0.01)


@pytest.mark.slow
def test_the_picked_point_runs_and_its_report_names_it(front, tmp_path):
    out = tmp_path / "run"
    assert (
        main(
            [
                "run",
                "--controller-file",
                str(front / "tuned.toml"),
                "--out",
                str(out),
                "--no-plots",
                "--no-animation",
            ]
        )
        == 0
    )
    doc = json.loads((front / "result.json").read_text())
    point, size = doc["pick"]["point"], doc["front_size"]
    html = (out / "report.html").read_text()
    assert f"pareto point {point} of {size}, pick knee" in html and "Pareto front" in html
    m = json.loads((out / "metrics.json").read_text())
    assert m["max_abs_u"] == pytest.approx(doc["pick"]["values"]["peak_force_N"], rel=0.01)


@pytest.mark.slow
def test_roa_front_reproduced_by_analyze_roa(tmp_path, capsys):
    out = tmp_path / "roa"
    assert (
        main(
            [
                "tune",
                "--method",
                "nsga2",
                "--objectives",
                "settling,peak_force,roa",
                "--u-max",
                "20",
                "--population",
                "8",
                "--generations",
                "2",
                "--seed",
                "0",
                "--tilt-max",
                "30",
                "--tilt-step",
                "2",
                "--out",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    capsys.readouterr()
    rows = _read_csv(out / "pareto.csv")
    assert "roa_deg" in rows[0] and "roa_search_deg" in rows[0]
    F = [(float(r["settling_s"]), float(r["peak_force_N"]), -float(r["roa_deg"])) for r in rows]
    for i, a in enumerate(F):
        assert not any(_dominates(b, a) for j, b in enumerate(F) if j != i)
    picks = np.random.default_rng(1).choice(len(rows), size=min(3, len(rows)), replace=False)
    for i in picks:
        spec = tmp_path / f"p{i}.toml"
        spec.write_text(f'[controller]\ntype = "lqr"\nQ = {rows[i]["Q"]}\nR = {rows[i]["R"]}\n')
        assert (
            main(
                ["analyze", "roa", "--controller-file", str(spec), "--u-max", "20", "--grid", "21", "--json"]
            )
            == 0
        )
        roa = json.loads(capsys.readouterr().out)["max_equal_tilt_deg"]
        # both are DOP853 bisections to 0.01 deg of the same boundary
        assert roa == pytest.approx(float(rows[i]["roa_deg"]), abs=0.011)
