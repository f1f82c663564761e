"""Estimation scenarios: strict loading, the run, outputs and the `attopt estimate` command."""
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from attopt.cli import main
from yaml_variants import variant
from attopt.dynamics.quaternion import quat_rotate_to_inertial
from attopt.errors import SpecError
from attopt.scenario import (load_scenario, run_scenario, scenario_from_dict, truth_attitude,
                             write_outputs)
from attopt.scenario import output as output_mod

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "problems" / "estimation_leo_slew.yaml"


@pytest.fixture(scope="module")
def base():
    with open(SHIPPED) as fh:
        return yaml.safe_load(fh)


@pytest.fixture(scope="module")
def short_run(base):
    d = variant(base, duration_s=480, output__settle_s=120)
    return run_scenario(scenario_from_dict(d, "short.yaml"))


# ------------------------------------------------------------------ loading

def test_shipped_scenario_loads():
    sc = load_scenario(SHIPPED)
    assert sc.name == "leo_slew_mekf"
    assert set(sc.sensors) == {"star_tracker", "sun_sensor", "magnetometer"}
    np.testing.assert_allclose(np.linalg.norm(sc.initial_error_rad), np.deg2rad(60))
    assert sc.mekf.sigma_arw_rad_sqrt_s == 1e-5
    np.testing.assert_allclose(sc.sensors["star_tracker"].sigma_cross_rad,
                               5 / 206264.806, rtol=1e-6)


def test_unknown_key_did_you_mean(base):
    d = variant(base, sensors__star_tracker__sigma_cros_arcsec=5)
    with pytest.raises(SpecError, match="did you mean 'sigma_cross_arcsec'") as e:
        scenario_from_dict(d, "my.yaml")
    assert "my.yaml" in str(e.value) and "sensors.star_tracker" in str(e.value)


def test_misspelt_required_key_is_one_line_with_the_suggestion(base):
    # "duraton_s" is both an unknown key and a missing "duration_s": one message, one line
    d = variant(base, duration_s=None)
    d["duraton_s"] = 1800
    with pytest.raises(SpecError) as e:
        scenario_from_dict(d, "my.yaml")
    msg = str(e.value)
    assert "\n" not in msg and "did you mean 'duration_s'" in msg and "missing" not in msg
    assert e.value.field == "<top level>"
    d["sensors"]["magnetometer"]["sigma_nt"] = d["sensors"]["magnetometer"].pop("sigma_nT")
    with pytest.raises(SpecError, match=r"2 problems: .*'sigma_nT'.*'duration_s'") as e:
        scenario_from_dict(d, "my.yaml")
    assert "\n" not in str(e.value)


def test_bare_unitless_key_is_refused(base):
    d = variant(base, attitude__rate=[0, 0, 1])
    with pytest.raises(SpecError, match="'rate' has no unit; write one of 'rate_deg_s'"):
        scenario_from_dict(d, "my.yaml")


@pytest.mark.parametrize("changes,match", [
    ({"sensors__star_tracker__rate_hz": 3}, "must divide the gyro rate"),
    ({"sensors__star_tracker__sigma_cross_arcsec": -1}, "sigma_cross_arcsec"),
    ({"attitude__rate_deg_s": None}, "needs q0_BN and rate_deg_s"),
    ({"attitude__q0_BN": [0, 0, 0, 2]}, "attitude.q0_BN"),
    ({"attitude__profile": "tumble"}, "attitude.profile"),
    ({"estimator__mekf__initial_error_axis_B": [0, 0, 0]}, "initial_error_axis_B"),
    ({"estimator__mekf__gate_probability": 1.5}, "gate_probability"),
    ({"output__settle_s": 5000}, "output.settle_s"),
    ({"seed": None}, "required key 'seed' is missing"),
    ({"sensors__gyro__arw_rad_sqrt_s": "1e-5x"}, "arw_rad_sqrt_s"),
    ({"attitude__rate_deg_s": [0, 0, 400]}, "exceeds the gyro range"),
    ({"sensors__gyro__rate_hz": 0.5, "sensors__star_tracker__rate_hz": 0.5,
      "sensors__sun_sensor__rate_hz": 0.5, "sensors__magnetometer__rate_hz": 0.5,
      "output__record_rate_hz": 0.5, "attitude__rate_deg_s": [0, 0, 200]},
     "per gyro sample"),
    ({"orbit__epoch_jd": 5.0}, "orbit.epoch_jd"),
    # runs too short to hold a sample (was a numpy traceback from an empty reduction)
    ({"duration_s": 0.5, "output__settle_s": 0}, "sensors.star_tracker.rate_hz"),
    ({"duration_s": 10.5, "output__settle_s": 10.2, "output__record_rate_hz": 0.1},
     "no recorded epoch after settle_s"),
])
def test_bad_values_name_the_field(base, changes, match):
    with pytest.raises(SpecError, match=match) as e:
        scenario_from_dict(variant(base, **changes), "bad.yaml")
    assert "bad.yaml" in str(e.value)


def test_sensor_combinations_checked(base):
    d = variant(base, sensors__star_tracker=None, sensors__sun_sensor=None,
                sensors__magnetometer=None, estimator__wahba=None)
    with pytest.raises(SpecError, match="at least one of"):
        scenario_from_dict(d)
    d = variant(base, sensors__sun_sensor=None)
    with pytest.raises(SpecError, match="estimator.wahba"):
        scenario_from_dict(d)


# ------------------------------------------------------------------ truth and run

def test_nadir_profile_points_z_to_nadir(base):
    d = variant(base, attitude={"profile": "nadir"})
    sc = scenario_from_dict(d)
    t = np.linspace(0, 3000, 7)
    q = truth_attitude(sc, t)
    r, _ = sc.environment.orbit.state(t)
    z_N = quat_rotate_to_inertial(q, np.array([0, 0, 1.0]))
    np.testing.assert_allclose(z_N, -r / np.linalg.norm(r, axis=-1, keepdims=True), atol=1e-12)
    assert np.all(np.sum(q[1:] * q[:-1], -1) > 0)    # continuous sign


def test_run_accuracy_matches_star_tracker_and_farrenkopf(short_run):
    r = short_run
    ok = r.t_s >= 120
    rms = np.sqrt(np.mean(r.err_B_rad[ok] ** 2, 0))
    a = r.analytic
    # star tracker boresight is -z_B: x, y see the cross-boresight noise, z the roll noise
    ss = np.array([a["farrenkopf_sigma_att_post_cross_rad"]] * 2
                  + [a["farrenkopf_sigma_att_post_roll_rad"]])
    # the filter's own steady-state sigma is the analytic one (the Sun sensor and magnetometer
    # add little next to a 5"/40" tracker): two-sided, 5 %
    np.testing.assert_allclose(r.sigma_B_rad[ok].mean(0), ss, rtol=0.05)
    # the actual error: 360 s of strongly correlated samples, so a wide but two-sided band
    assert np.all((rms > 0.5 * ss) & (rms < 1.6 * ss)), rms / ss
    assert np.mean(np.abs(r.err_B_rad[ok]) <= 3 * r.sigma_B_rad[ok]) > 0.97
    # the run starts in eclipse: Sun sensor unavailable first, then used
    sun = r.sensors["sun_sensor"]
    assert not sun["valid"][:100].any() and sun["valid"].any()
    assert sun["missing"] == int((~sun["valid"]).sum())
    # the per-epoch Wahba solution is flagged, never wrong, while the Sun is missing
    w = r.wahba
    np.testing.assert_array_equal(w["valid"], sun["valid"])
    assert np.isnan(w["q_BN"][~w["valid"]]).all()
    assert np.nanmax(w["err_rad"]) < 0.05


def test_run_is_deterministic(base):
    d = variant(base, duration_s=20, output__settle_s=0)
    a = run_scenario(scenario_from_dict(d))
    b = run_scenario(scenario_from_dict(d))
    np.testing.assert_array_equal(a.q_est_BN, b.q_est_BN)


# ------------------------------------------------------------------ outputs and CLI

def test_outputs_written_and_summary(short_run, tmp_path):
    out = tmp_path / "res"
    s = write_outputs(short_run, out, plots=True)
    names = {p.name for p in out.iterdir()}
    assert names == {"history.npz", "history.csv", "summary.json", "error.png", "bias.png",
                     "sensors.png"}
    js = json.loads((out / "summary.json").read_text())
    assert js == json.loads(json.dumps(s))
    assert set(js["attitude_error"]["rms_rad"]) == {"x", "y", "z"}
    assert js["sensors"]["sun_sensor"]["available_fraction"] < 1
    assert "final_estimate_rad_s" in js["gyro_bias"]
    # filter consistency: mean NIS of the accepted star-tracker updates ~ 3 (its dof)
    assert 2.0 < js["sensors"]["star_tracker"]["mean_nis_after_settle"] < 4.0
    h = np.load(out / "history.npz")
    assert h["err_B_rad"].shape == (len(short_run.t_s), 3)
    csv = (out / "history.csv").read_text().splitlines()
    assert csv[0].startswith("t_s,err_B_x_rad") and len(csv) == len(short_run.t_s) + 1
    with pytest.raises(SpecError, match="not empty"):
        write_outputs(short_run, out, plots=False)
    write_outputs(short_run, out, plots=False, force=True)
    assert not (out / "error.png").exists()


def test_failure_leaves_nothing(short_run, tmp_path, monkeypatch):
    def boom(*a):
        raise RuntimeError("disk full")
    monkeypatch.setattr(output_mod, "_plots", boom)
    with pytest.raises(RuntimeError):
        write_outputs(short_run, tmp_path / "res")
    assert list(tmp_path.iterdir()) == []


def test_cli_estimate(base, tmp_path, capsys):
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(variant(base, duration_s=30, output__settle_s=10)))
    assert main(["estimate", str(f), "--out", str(tmp_path / "o"), "--no-plots"]) == 0
    assert (tmp_path / "o" / "summary.json").exists()
    assert "MEKF attitude error" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(variant(base, duration_s=30, sensors__gyro__rate_hz=-1)))
    assert main(["estimate", str(bad), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "rate_hz" in err and "Traceback" not in err
    assert not (tmp_path / "o2").exists()


def test_cli_refuses_a_taken_output_before_running(base, tmp_path, capsys, monkeypatch):
    import attopt.cli.estimate as est

    def no_run(*a):
        raise AssertionError("the scenario must not be flown when --out is unusable")
    monkeypatch.setattr(est, "run_scenario", no_run)
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(variant(base, duration_s=30, output__settle_s=10)))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("x")
    (tmp_path / "afile").write_text("x")
    for out, msg in (("full", "not empty"), ("afile", "not a directory")):
        assert main(["estimate", str(f), "--out", str(tmp_path / out)]) == 2
        err = capsys.readouterr().err
        assert msg in err and "--out" in err and err.count("\n") == 1
    assert (tmp_path / "full" / "keep.txt").read_text() == "x"
    assert (tmp_path / "afile").read_text() == "x"


def test_star_vector_mode_quest_frames_and_wahba_sources(base):
    d = variant(base, duration_s=150, output__settle_s=60,
                sensors__star_tracker__output="star_vectors",
                estimator__wahba={"method": "quest", "sensors": ["star_tracker", "magnetometer"]})
    r = run_scenario(scenario_from_dict(d))
    st = r.sensors["star_tracker"]
    assert st["accepted"] == len(st["t_s"]) and st["rejected"] == 0 and st["resets"] == 0
    ok = r.t_s >= 60
    assert np.mean(np.abs(r.err_B_rad[ok]) <= 3 * r.sigma_B_rad[ok]) > 0.97
    assert np.sqrt(np.mean(r.err_B_rad[ok, :2] ** 2)) < 2e-5       # rad, cross-boresight
    assert r.wahba["sensors"] == ["star_tracker", "magnetometer"]
    assert r.wahba["valid"].all() and np.nanmax(r.wahba["err_rad"]) < 1e-3


@pytest.mark.parametrize("wahba,match", [
    ({"sensors": ["star_tracker", "sun_sensor"]}, "not a configured vector sensor"),
    ({"sensors": ["sun_sensor", "sun_sensor"]}, "listed twice"),
    ({"sensors": ["magnetometer"]}, "needs two directions"),
    ({"sensors": ["gyro"]}, "estimator.wahba.sensors"),
])
def test_wahba_sources_checked(base, wahba, match):
    with pytest.raises(SpecError, match=match):
        scenario_from_dict(variant(base, estimator__wahba=wahba))
