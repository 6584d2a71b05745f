"""The sweep runner: plans, local processes against a Dask LocalCluster (same table), resume
after an interruption, and failures recorded rather than fatal."""

import numpy as np
import pytest

from phrod import sweep
from phrod.cli import main
from phrod.sweep import scenarios

TABLE_7 = {"stiffness0": 27.5713, "damping0": 0.2821, "force_factor0": 0.7557e6}


def plan(count, seed=0):
    bounds = {name: (value / 1.5, value * 1.5) for name, value in TABLE_7.items()}
    cases = sweep.latin_hypercube_plan(bounds, count, seed=seed, log=bounds)
    for case in cases:
        case["seed"] = 3
    return cases


def metrics(rows):
    return {row["case_id"]: {k: v for k, v in row.items() if k != "wall_time_s"} for row in rows}


def test_plans():
    np.testing.assert_allclose(sweep.parse_range("1:100:3", log=True), [1, 10, 100])
    np.testing.assert_allclose(sweep.parse_range("0:1:5"), [0, 0.25, 0.5, 0.75, 1])
    grid = sweep.grid_plan(kt=[1, 2], bt=[3, 4, 5])
    assert len(grid) == 6 and grid[1] == {"kt": 1.0, "bt": 4.0}
    lhs = sweep.latin_hypercube_plan({"a": (0, 1), "b": (1, 100)}, 10, seed=1, log={"b"})
    a = sorted(case["a"] for case in lhs)
    assert all(k / 10 <= value < (k + 1) / 10 for k, value in enumerate(a))  # one per stratum
    assert lhs == sweep.latin_hypercube_plan({"a": (0, 1), "b": (1, 100)}, 10, seed=1, log={"b"})
    assert all(1 <= case["b"] <= 100 for case in sweep.random_plan({"b": (1, 100)}, 5, log={"b"}))
    with pytest.raises(ValueError, match="start:stop:count"):
        sweep.parse_range("1:100")
    with pytest.raises(ValueError, match="log scale"):
        sweep.parse_range("0:10:3", log=True)


def test_local_processes_and_dask_give_the_same_table(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    cases = plan(6)
    local = sweep.run_sweep(scenarios.identify_piezo, cases, tmp_path / "local.csv", workers=2,
                            progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = sweep.run_sweep(scenarios.identify_piezo, cases, tmp_path / "dask.csv",
                                 scheduler=client, progress=False)
    assert all(row["status"] == "ok" for row in local)
    assert metrics(local) == metrics(remote)
    assert metrics(sweep.read_table(tmp_path / "local.csv")) == metrics(local)
    # Every start converges to the same optimum.
    fitted = [row["fit_stiffness"] for row in local]
    assert max(fitted) - min(fitted) < 1e-3 * np.mean(fitted)


def test_resume_runs_only_the_missing_cases(tmp_path):
    cases = plan(6, seed=2)
    out = tmp_path / "sweep.csv"
    first = sweep.run_sweep(scenarios.identify_piezo, cases[:3], out, workers=1, progress=False)
    second = sweep.run_sweep(scenarios.identify_piezo, cases, out, workers=2, progress=False)
    assert len(second) == 6
    # The three finished cases were read back, not rerun: same wall times to the digit.
    assert [row["wall_time_s"] for row in second[:3]] == [row["wall_time_s"] for row in first]
    assert [row["case_id"] for row in second] == [sweep.case_id(case) for case in cases]


def test_a_failing_case_is_recorded_not_fatal(tmp_path):
    cases = plan(3, seed=4)
    cases[1]["noise_um"] = -1.0  # invalid: the scenario raises ValueError
    rows = sweep.run_sweep(scenarios.identify_piezo, cases, tmp_path / "s.csv", workers=2,
                           progress=False)
    assert [row["status"] for row in rows] == ["ok", "error", "ok"]
    assert "noise_std" in rows[1]["error"]
    table = sweep.read_table(tmp_path / "s.csv")
    assert table[1]["status"] == "error" and table[0]["nrmse"] > 0


def test_sweep_identify_command(tmp_path, capsys):
    out = tmp_path / "starts.csv"
    assert main(["sweep", "identify", "--starts", "4", "--workers", "2", "--out", str(out),
                 "--no-progress"]) == 0
    assert "4 of 4 cases succeeded" in capsys.readouterr().out
    assert len(sweep.read_table(out)) == 4


def test_sweep_stability_command_gives_the_gain_map_table(tmp_path, capsys):
    out = tmp_path / "map.csv"
    figure = tmp_path / "map.png"
    assert main(["sweep", "stability", "--kt", "0.5:50:3", "--bt", "0.1:1:2", "--log",
                 "--elements", "6", "--workers", "2", "--out", str(out), "--no-progress",
                 "--plot", str(figure)]) == 0
    rows = sweep.read_table(out)
    assert len(rows) == 6
    by_gain = {(row["kt"], row["bt"]): row for row in rows}
    # Kt = 0.5 N/m is stable at both bt; the thesis-like Kt = 50 N/m at bt = 0.1 is not.
    assert all(by_gain[(0.5, bt)]["stable"] == 1 for bt in (0.1, 1.0))
    assert by_gain[(50.0, 0.1)]["stable"] == 0
    assert figure.stat().st_size > 10_000


def test_robustness_scenario_nominal_plant_matches_the_plain_scan_and_a_soft_tube_is_flagged():
    nominal = scenarios.robustness({"elements": 6, "duration": 2.0, "feedforward": 1})
    from phrod.scenarios import scan

    direct = scan.tracking_metrics(scan.run_spiral(duration=2.0, settle=0.3, elements=6,
                                                   feedforward=True))
    assert nominal["stable"] == 1
    assert nominal["max_error_fraction"] == pytest.approx(direct["max_error_fraction"], rel=1e-9)
    # Eq. (61) cancels the tube's K as the controller believes it: a tube 20 % softer leaves a
    # negative spring of 5.5 N/m against Kt = 1 N/m, and the loop is unstable.
    soft = scenarios.robustness({"elements": 6, "k_factor": 0.8})
    assert soft["stable"] == 0 and soft["max_real_part"] > 0


def test_sweep_robustness_command_runs_the_observer_law_on_perturbed_plants(tmp_path, capsys):
    out = tmp_path / "robust.csv"
    assert main(["sweep", "robustness", "--controller", "observer", "--samples", "2",
                 "--spread", "0.05", "--duration", "1", "--ease", "0.1", "--elements", "6",
                 "--workers", "1", "--out", str(out), "--no-progress"]) == 0
    rows = sweep.read_table(out)
    assert len(rows) == 2
    assert "of 2 plants stable" in capsys.readouterr().out
    for row in rows:
        # The command ran the observer law with the eased spiral and the observer's gains: the
        # scenario called directly on the same perturbed plant gives the same figures.
        assert row["feedback"] == "observer" and row["ease"] == 0.1
        case = {key: row[key] for key in ("e_factor", "damping_factor", "length_factor",
                                          "k_factor", "b_factor")}
        case.update(feedback="observer", kt=50.0, bt=1.0, elements=6, duration=1.0,
                    feedforward=1, ease=0.1)
        direct = scenarios.robustness(case)
        assert int(row["stable"]) == direct["stable"]
        assert float(row["max_error_fraction"]) == pytest.approx(direct["max_error_fraction"],
                                                                 rel=1e-9)
    assert main(["sweep", "robustness", "--ease", "0.7", "--out", str(out)]) != 0
    assert "--ease = 0.7 is invalid" in capsys.readouterr().err
