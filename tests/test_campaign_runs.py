"""Campaign runs: identical tables on 1 and 2 local workers and on a real dask LocalCluster,
resume after a killed campaign, failing runs recorded, a run re-created alone, statistics
against closed forms, requirement checks against independent bounds."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from attopt.campaign import execute, load_campaign, reproduce
from attopt.campaign.results import TIMING_COLUMNS
from attopt.campaign.stats import (clopper_pearson, percentile_upper_bound, runs_needed, wilson)
from attopt.cli import main
from attopt.errors import SpecError
from attopt.problem.examples import single_axis_time

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "problems" / "campaign_single_axis_nominal.yaml"
THETA, J_Z, U_Z = math.pi / 2, 2.0, 0.5          # the nominal's closed-form parameters


def _write(tmp_path, name="c.yaml", **over):
    data = {"name": "sa", "nominal": str(NOMINAL), "kind": "slew", "seed": 2024, "runs": 4,
            "dispersions": {
                "spacecraft.inertia_kg_m2": {"type": "inertia",
                                             "moments_half_width_fraction": [0, 0, 0.2]},
                "actuators[0].max_torque_Nm[2]": {"type": "normal", "sigma_fraction": 0.05}},
            "output": {"plots": False, "history_points": 50}}
    data.update(over)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def _comparable(df):
    return df.drop(columns=[c for c in df.columns if c in TIMING_COLUMNS])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The 4-run resolve campaign on one worker (in-process): the table every other way of
    running it must reproduce bit for bit."""
    tmp = tmp_path_factory.mktemp("ref")
    camp = load_campaign(_write(tmp))
    res = execute(camp, tmp / "out", workers=1, progress=False)
    return tmp, res.table()


def test_resolve_matches_closed_form_per_run(reference):
    _, df = reference
    assert (df.status == "ok").all() and len(df) == 4
    J = df["draw.spacecraft.inertia_kg_m2.Jzz"]
    u = df["draw.actuators[0].max_torque_Nm[2]"]
    np.testing.assert_allclose(df.final_time_s, single_axis_time(J, u, THETA), rtol=1e-6)
    assert J.min() >= 0.8 * J_Z and J.max() <= 1.2 * J_Z and J.nunique() == 4
    # verified solves: every constraint within a small fraction of its limit (dimensionless)
    assert "max_constraint_violation" not in df and \
        df.max_relative_constraint_violation.between(0, 1e-4).all()


def test_two_local_workers_give_the_identical_table(reference, tmp_path):
    ref_tmp, ref = reference
    res = execute(load_campaign(_write(ref_tmp)), tmp_path / "out2", workers=2, progress=False)
    pd.testing.assert_frame_equal(_comparable(res.table()), _comparable(ref))


def test_workers_fork_from_a_single_threaded_process_and_give_the_identical_table(reference,
                                                                                  tmp_path):
    """From a single-threaded process (the command line; pytest-xdist's workers run threads, so
    in a fresh interpreter) the local workers are forked: same table as one worker."""
    ref_tmp, ref = reference
    code = ("import logging, sys\n"
            "logging.basicConfig(level=logging.INFO, stream=sys.stdout)\n"
            "from attopt.campaign import execute, load_campaign\n"
            f"r = execute(load_campaign({str(_write(ref_tmp))!r}), {str(tmp_path / 'outf')!r}, "
            "workers=2, progress=False)\n"
            f"r.table().to_parquet({str(tmp_path / 'table.parquet')!r})\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "2 local worker processes (start method fork)" in out.stdout, out.stdout
    res = pd.read_parquet(tmp_path / "table.parquet")
    pd.testing.assert_frame_equal(_comparable(res), _comparable(ref))


def test_workers_are_not_forked_while_other_threads_run():
    import threading

    from attopt.campaign.engine import _context
    stop = threading.Event()
    th = threading.Thread(target=stop.wait)
    th.start()
    try:
        assert _context("slew").get_start_method() != "fork"
    finally:
        stop.set()
        th.join()


@pytest.mark.slow
def test_dask_local_cluster_gives_the_identical_table(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    ref_tmp, ref = reference
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        res = execute(load_campaign(_write(ref_tmp)), tmp_path / "outd",
                      scheduler=cluster.scheduler_address, progress=False)
    pd.testing.assert_frame_equal(_comparable(res.table()), _comparable(ref))


def test_one_run_recreated_alone_is_bit_identical(reference, tmp_path):
    ref_tmp, ref = reference
    rec = reproduce(load_campaign(_write(ref_tmp)), 2, tmp_path / "run2")
    row = ref[ref.run == 2].iloc[0]
    for k, v in rec.figures.items():
        if k not in TIMING_COLUMNS:
            assert v == row[k], k
    for k, v in rec.params.items():
        assert v == row[f"draw.{k}"]
    # the drawn input file solves to the same optimum through the ordinary loader
    drawn = yaml.safe_load((tmp_path / "run2" / "input.yaml").read_text())
    assert drawn["actuators"][0]["max_torque_Nm"][2] == row["draw.actuators[0].max_torque_Nm[2]"]
    assert json.loads((tmp_path / "run2" / "result.json").read_text())["run"] == 2


def test_resume_after_a_killed_campaign(reference, tmp_path):
    ref_tmp, ref = reference
    camp_file = _write(ref_tmp)
    out = tmp_path / "killed"
    code = ("import sys; from attopt.campaign import execute, load_campaign; "
            f"execute(load_campaign({str(camp_file)!r}), {str(out)!r}, workers=1, "
            "progress=False)")
    proc = subprocess.Popen([sys.executable, "-c", code], start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if len(list((out / "runs").glob("run_*.json"))) >= 2 if (out / "runs").exists() \
                    else False:
                break
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    done = sorted((out / "runs").glob("run_*.json"))
    assert 2 <= len(done) < 4, "the kill should land mid-campaign"
    mtimes = {p.name: p.stat().st_mtime_ns for p in done}
    (out / "runs" / ".run_000003.json.half.tmp").write_text("{ half written")  # a torn temp
    res = execute(load_campaign(camp_file), out, workers=1, progress=False)
    for p in done:                                   # finished runs were not run again
        assert p.stat().st_mtime_ns == mtimes[p.name]
    assert not list((out / "runs").glob(".*.tmp"))
    pd.testing.assert_frame_equal(_comparable(res.table()), _comparable(ref))


def test_other_campaign_in_the_folder_is_refused(reference, tmp_path):
    ref_tmp, _ = reference
    out = tmp_path / "o"
    execute(load_campaign(_write(ref_tmp, runs=1)), out, workers=1, progress=False)
    other = load_campaign(_write(ref_tmp, "c2.yaml", seed=99, runs=1))
    with pytest.raises(SpecError, match="different campaign") as e:
        execute(other, out, workers=1, progress=False)
    assert e.value.field == "--out"
    res = execute(other, out, workers=1, progress=False, force=True)
    assert res.n_runs == 1 and res.records[0]["seed"] == 99


# ---- cheap campaigns (closed-form eigenaxis time, no solve) ---------------------------------

def test_failing_runs_are_recorded_and_do_not_stop_the_campaign(tmp_path):
    camp = load_campaign(_write(tmp_path, runs=30, slew={"mode": "eigenaxis"}, dispersions={
        "actuators[0].max_torque_Nm[2]": {"type": "uniform", "low": -0.1, "high": 0.5}}))
    res = execute(camp, tmp_path / "out", workers=1, progress=False)
    df = res.table()
    u = df["draw.actuators[0].max_torque_Nm[2]"]
    bad = df.status == "failed"
    assert bad.any() and (~bad).any()
    assert (bad == (u <= 0)).all()                      # exactly the unphysical draws failed
    assert (df.error_type[bad] == "SpecError").all()
    assert df.detail[bad].str.contains("actuators\\[0\\].max_torque_Nm").all()
    assert df.eigenaxis_time_s[bad].isna().all()
    s = res.summary()
    assert s["failed"] == int(bad.sum())
    assert {f["run"] for f in s["failures"]} == set(df.run[bad])
    assert all(f["seed"] == 2024 and f["spawn_key"] == [f["run"]] for f in s["failures"])


def test_statistics_match_the_closed_form_distribution(tmp_path):
    """J_z ~ U(a, b) through t = 2 sqrt(theta J / u): mean 2 sqrt(theta/u) E[sqrt J] with
    E[sqrt J] = 2/3 (b^1.5 - a^1.5) / (b - a), CDF F(t) = (u t^2 / (4 theta) - a) / (b - a)."""
    n = 600
    camp = load_campaign(_write(tmp_path, runs=n, slew={"mode": "eigenaxis"}, output={
        "plots": False}, dispersions={"spacecraft.inertia_kg_m2": {
            "type": "inertia", "moments_half_width_fraction": [0, 0, 0.25]}}))
    res = execute(camp, tmp_path / "out", workers=1, progress=False)
    a, b = 0.75 * J_Z, 1.25 * J_Z
    c = 2 * math.sqrt(THETA / U_Z)
    mean = c * (2 / 3) * (b ** 1.5 - a ** 1.5) / (b - a)
    var = c ** 2 * (a + b) / 2 - mean ** 2
    st = res.summary()["figures"]["eigenaxis_time_s"]
    assert st["n"] == n
    assert abs(st["mean"] - mean) < 4 * math.sqrt(var / n)
    assert st["std"] == pytest.approx(math.sqrt(var), rel=0.12)
    for p in ("50", "90", "99"):
        t = st["percentiles"][p]
        F = (U_Z * t ** 2 / (4 * THETA) - a) / (b - a)
        q = float(p) / 100
        assert abs(F - q) < 4 * math.sqrt(q * (1 - q) / n) + 1 / n
    assert st["max"] <= c * math.sqrt(b) and st["min"] >= c * math.sqrt(a)
    worst = st["worst"][0]
    assert worst["value"] == st["max"]
    # t is monotone in J_z: rank correlation exactly 1; Jzz (equal to moment[2]) listed once,
    # the constant moments not at all
    sens = res.summary()["sensitivity_spearman"]["eigenaxis_time_s"]
    assert [r["parameter"] for r in sens] == ["spacecraft.inertia_kg_m2.moment[2]"]
    assert sens[0]["spearman_rho"] == pytest.approx(1.0, abs=1e-12)


def test_open_loop_inertia_error_matches_closed_form(tmp_path):
    """The nominal bang-bang torque flown on J_z' turns theta J_z / J_z' and ends at rest."""
    camp = load_campaign(_write(tmp_path, runs=3, slew={"mode": "open_loop"}, dispersions={
        "spacecraft.inertia_kg_m2": {"type": "inertia",
                                     "moments_half_width_fraction": [0, 0, 0.2]}}))
    df = execute(camp, tmp_path / "out", workers=1, progress=False).table()
    Jp = df["draw.spacecraft.inertia_kg_m2.Jzz"]
    expected = np.degrees(THETA * np.abs(1 - J_Z / Jp))
    np.testing.assert_allclose(df.final_attitude_error_deg, expected, rtol=1e-4, atol=1e-4)
    assert (df.final_rate_deg_s < 1e-3).all()


def test_requirements_with_confidence_bounds(tmp_path):
    camp = load_campaign(_write(tmp_path, runs=40, slew={"mode": "eigenaxis"}, requirements=[
        {"figure": "eigenaxis_time_s", "max": 100.0, "percentile": 90, "confidence": 0.9},
        {"figure": "eigenaxis_time_s", "max": 100.0, "percentile": 99.73, "confidence": 0.9},
        {"name": "fast", "figure": "eigenaxis_time_s", "max": 5.0, "percentile": 50,
         "method": "wilson"},
        {"figure": "eigenaxis_time_s", "min": 4.0, "percentile": 80}]))
    res = execute(camp, tmp_path / "out", workers=1, progress=False)
    r = res.requirement_checks()
    assert r[0]["passed"] and r[0]["n_satisfied"] == 40
    # 40/40 only shows 0.944 at 90 %: not 99.73 %, which would need 852 runs without failure
    assert not r[1]["passed"] and r[1]["runs_needed_zero_failures"] == 852
    k = int((res.table().eigenaxis_time_s <= 5.0).sum())
    assert r[2]["n_satisfied"] == k
    assert r[2]["probability_lower_bound"] == pytest.approx(wilson(k, 40, 0.9)[0])
    assert r[2]["passed"] == (wilson(k, 40, 0.9)[0] >= 0.5)
    assert not res.passed
    # percentile bounds sit on the safe side of the sample percentile; the min requirement
    # concerns the 20th percentile
    t = np.sort(res.table().eigenaxis_time_s.to_numpy())
    assert r[0]["percentile_confidence_bound"] >= r[0]["sample_percentile"]
    assert r[3]["sample_percentile"] == np.percentile(t, 20, method="lower")
    assert r[3]["percentile_confidence_bound"] <= r[3]["sample_percentile"]
    assert r[3]["percentile_confidence_bound"] == -percentile_upper_bound(-t, 80, 0.9)


def test_clopper_pearson_against_the_binomial_tail():
    from scipy.optimize import brentq
    from scipy.stats import binom
    for k, n, c in ((37, 40, 0.9), (852, 852, 0.9), (5, 100, 0.95)):
        lo, hi = clopper_pearson(k, n, c)
        # the exact lower bound p solves P(X >= k | p) = 1 - c
        ref = brentq(lambda p: binom.sf(k - 1, n, p) - (1 - c), 1e-12, 1 - 1e-12)
        assert lo == pytest.approx(ref, rel=1e-9)
        if k < n:
            ref_hi = brentq(lambda p: binom.cdf(k, n, p) - (1 - c), 1e-12, 1 - 1e-12)
            assert hi == pytest.approx(ref_hi, rel=1e-9)
    assert clopper_pearson(0, 10, 0.9)[0] == 0.0
    assert runs_needed(0.99, 0.95) == 299            # the classic zero-failure 299 for 99/95


def test_percentile_upper_bound_covers():
    """The order-statistic bound covers the true percentile in >= confidence of samples."""
    rng = np.random.default_rng(3)
    cover = 0
    trials = 400
    for _ in range(trials):
        x = rng.standard_normal(100)
        ub = percentile_upper_bound(x, 90, 0.9)
        cover += ub >= 1.2815515655446004              # the 90th percentile of N(0, 1)
    assert cover / trials >= 0.9 - 3 * math.sqrt(0.09 / trials)
    assert percentile_upper_bound(np.arange(10.0), 99.73, 0.9) is None


# ---- estimation campaign, command line, plots --------------------------------------------------

@pytest.mark.slow
def test_estimation_campaign_command_line(tmp_path):
    nominal = yaml.safe_load((ROOT / "problems" / "estimation_leo_slew.yaml").read_text())
    data = {"name": "est", "nominal": str(ROOT / "problems" / "estimation_leo_slew.yaml"),
            "kind": "estimate", "seed": 5, "runs": 3,
            "overrides": {"duration_s": 40, "output.settle_s": 20,
                          "estimator.mekf.initial_error_deg": 0.5},
            "dispersions": {
                "sensors.gyro.bias_deg_h": {"type": "normal", "sigma": [1.0, 1.0, 1.0]},
                "attitude.q0_BN": {"type": "random_rotation", "rms_deg": 5.0},
                "sensors.star_tracker.boresight_B": {"type": "random_rotation",
                                                     "rms_deg": 0.5}},
            # the converged MEKF is within 1 deg after settle (it starts 0.5 deg off); and a
            # bound no run can meet (1e-6 arcsec), which must be reported as failed
            "requirements": [{"figure": "att_err_rms_arcsec", "max": 3600.0, "percentile": 50,
                              "confidence": 0.8},
                             {"figure": "att_err_rms_arcsec", "max": 1e-6, "percentile": 50,
                              "confidence": 0.8}]}
    assert "seed" in nominal
    p = tmp_path / "est.yaml"
    p.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    code = main(["campaign", str(p), "--out", str(out), "--workers", "1", "--no-progress"])
    assert code == 1                 # the impossible requirement is not met: exit 1
    df = pd.read_parquet(out / "results.parquet")
    csv = pd.read_csv(out / "results.csv")
    num = [c for c in df.columns if c.startswith("draw.") or c in s_fig(out)]
    pd.testing.assert_frame_equal(df[num], csv[num])     # CSV keeps every digit (%.17g)
    assert (df.status == "ok").all() and df.noise_seed.nunique() == 3
    assert df.att_err_rms_arcsec.gt(0).all()
    s = json.loads((out / "summary.json").read_text())
    assert set(s["figures"]["att_err_rms_arcsec"]["percentiles"]) == {"50", "90", "99",
                                                                       "99.73"}
    assert s["requirements"][0]["passed"] is True and s["requirements"][1]["passed"] is False
    for f in ("envelopes.png", "figures.png", "sensitivity.png"):
        assert (out / "plots" / f).stat().st_size > 1000
    # --run re-creates run 1 with the same figures
    code = main(["campaign", str(p), "--run", "1", "--out", str(tmp_path / "r1")])
    assert code == 0
    r1 = json.loads((tmp_path / "r1" / "result.json").read_text())
    row = df[df.run == 1].iloc[0]
    assert all(r1["figures"][k] == row[k] for k in r1["figures"])


def s_fig(out):
    return json.loads((out / "summary.json").read_text())["figures"]


def test_command_line_errors_exit_2(tmp_path, capsys):
    p = _write(tmp_path, dispersions={"spacecraft.inertia_kg_m2": {"type": "inertia"}})
    assert main(["campaign", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "dispersions.spacecraft.inertia_kg_m2" in err and err.count("\n") == 1
    p = _write(tmp_path, "ok.yaml")
    assert main(["campaign", str(p), "--out", str(tmp_path / "o"), "--runs", "0"]) == 2
    assert "--runs" in capsys.readouterr().err


def test_scheduler_without_dask_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    camp = load_campaign(_write(tmp_path, runs=1, slew={"mode": "eigenaxis"}))
    with pytest.raises(SpecError, match="needs dask.distributed") as e:
        execute(camp, tmp_path / "o", scheduler="tcp://127.0.0.1:1", progress=False)
    assert e.value.field == "--scheduler"
    assert not (tmp_path / "o").exists()          # an unusable --scheduler writes nothing


def test_core_imports_without_dask_or_pandas():
    code = ("import sys; import attopt.campaign; "
            "bad = [m for m in ('dask', 'distributed', 'pandas') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_force_discards_a_folder_with_a_link_without_following_it(tmp_path):
    keep = tmp_path / "elsewhere"
    keep.mkdir()
    (keep / "precious.txt").write_text("x")
    out = tmp_path / "out"
    (out / "sub").mkdir(parents=True)
    (out / "sub" / "f.txt").write_text("old")
    (out / "link").symlink_to(keep, target_is_directory=True)
    camp = load_campaign(_write(tmp_path, runs=2, slew={"mode": "eigenaxis"}))
    with pytest.raises(SpecError, match="holds no campaign"):
        execute(camp, out, workers=1, progress=False)
    assert (out / "sub" / "f.txt").exists()                     # refused: nothing touched
    res = execute(camp, out, workers=1, progress=False, force=True)
    assert res.n_runs == 2 and sorted(p.name for p in out.iterdir()) == ["campaign.json",
                                                                         "runs"]
    assert (keep / "precious.txt").read_text() == "x"           # the link was not followed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.yaml", "elsewhere", "out"]


def test_run_alone_follows_the_output_folder_rule(tmp_path, monkeypatch, capsys):
    """--run I: refused on a non-empty folder, replaced with --force; without --out the
    campaign goes to results/<name> and the single run to results/<name>_run<I>."""
    p = _write(tmp_path, runs=3, slew={"mode": "eigenaxis"})
    out = tmp_path / "r1"
    assert main(["campaign", str(p), "--run", "1", "--out", str(out), "-q"]) == 0
    first = json.loads((out / "result.json").read_text())
    assert main(["campaign", str(p), "--run", "1", "--out", str(out), "-q"]) == 2
    assert "--force" in capsys.readouterr().err
    (out / "result.json").write_text("{}")
    assert main(["campaign", str(p), "--run", "1", "--out", str(out), "--force", "-q"]) == 0
    assert json.loads((out / "result.json").read_text())["figures"] == first["figures"]
    monkeypatch.chdir(tmp_path)
    assert main(["campaign", str(p), "--run", "2", "-q"]) == 0
    assert main(["campaign", str(p), "--workers", "1", "-q"]) == 0
    assert sorted(q.name for q in (tmp_path / "results").iterdir()) == ["sa", "sa_run2"]
    assert len(list((tmp_path / "results" / "sa" / "runs").glob("run_*.json"))) == 3


def test_runs_execute_with_single_threaded_blas():
    """The campaign's BLAS limit (engine.single_threaded_blas): one thread inside, the
    process's own setting restored after."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from attopt.campaign.engine import single_threaded_blas

    def blas_threads():
        return [p["num_threads"] for p in threadpoolctl.threadpool_info()
                if p["user_api"] == "blas"]
    before = blas_threads()
    assert before, "numpy's BLAS is not seen by threadpoolctl"
    with single_threaded_blas():
        assert blas_threads() == [1] * len(before)
    assert blas_threads() == before
