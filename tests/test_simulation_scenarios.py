"""Closed-loop scenarios: loading and strict errors, the loops of issue 8, outputs and the CLI.

MEKF pointing bound (derived from the sensor noise, stated here and in docs/scenario-schema.md):
per axis the filter's steady-state error is Farrenkopf's ``sigma_F,i`` (gyro ARW/RRW, star
tracker ``sigma_cross`` about the two axes across the boresight and ``sigma_roll`` about it,
its update interval); the PD loop (``J thetaddot + P thetadot + (K/4) theta = P n`` with the
gyro's white rate noise ``n`` of intensity ``ARW^2``; MRP: ``sigma ~ theta/4``) adds a control
jitter ``sigma_c^2 = ARW^2 P / (2 K/4)`` per axis. The pointing error norm is bounded by
``3 s`` at every sample and its RMS by ``1.5 s`` with ``s = sqrt(sum_i sigma_F,i^2 + 3
sigma_c^2)``.
"""
import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from attopt.problem.yaml_io import read_yaml

from attopt.cli import main
from yaml_variants import variant
from attopt.dynamics.quaternion import quat_conj, quat_from_axis_angle, quat_mul
from attopt.errors import SpecError
from attopt.estimation.analytic import farrenkopf_steady_state
from attopt.scenario.loader import any_scenario_from_dict, load_any_scenario, \
    validate_scenario_file
from attopt.simulation.build import SimulationScenario
from attopt.simulation.run import save_run, simulate, summarise

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
SIM_FILES = sorted(PROBLEMS.glob("sim_*.yaml"))
ARCSEC = np.pi / 180 / 3600


def _load(name):
    return read_yaml(PROBLEMS / name)     # the project's reader, as the loaders use it


@pytest.fixture(scope="module")
def pd():
    return _load("sim_rw_slew_pd.yaml")


@pytest.mark.parametrize("path", SIM_FILES, ids=lambda p: p.name)
def test_shipped_scenarios_validate(path):
    text = validate_scenario_file(path)
    assert "OK" in text and "closed-loop" in text


def test_estimation_scenarios_still_validate():
    for p in PROBLEMS.glob("estimation_*.yaml"):
        assert "estimation scenario" in validate_scenario_file(p)


@pytest.mark.parametrize("changes,field,match", [
    ({"controller__rate_hz": 3}, "controller.rate_hz", "must divide the loop rate"),
    ({"controller__pd": None}, "controller", "needs a 'pd' section"),
    ({"controller__pd__K_Nm": -1}, "controller.pd.K_Nm", ""),
    ({"controller__pd__K_nm": 1}, "controller.pd", "did you mean 'K_Nm'"),
    ({"controller__type": "lqr"}, "controller.type", ""),
    ({"manoeuvre__target": None}, "manoeuvre", "needs a target"),
    ({"manoeuvre__type": "detumble", "manoeuvre__target": None}, "manoeuvre.type",
     "flown with controller type 'bdot'"),
    ({"manoeuvre__target__attitude__angle_deg": None}, "manoeuvre.target.attitude", ""),
    ({"actuators__0__max_torque_Nm": -0.1}, "actuators[0]", ""),
    ({"spacecraft__inertia_kg_m2": [1, 2]}, "spacecraft.inertia_kg_m2", ""),
    ({"initial__rate_deg_s": [0, 0, "x"]}, "initial.rate_deg_s", ""),
    ({"simulation__rate_hz": 0}, "simulation.rate_hz", ""),
    ({"simulation__rate_hz": float("nan")}, "simulation.rate_hz", ""),
    ({"duration_s": 1e300}, "duration_s", ""),
    ({"output__settle_s": 400}, "output.settle_s", "shorter than duration_s"),
    ({"output__record_rate_hz": 3}, "output.record_rate_hz", "must divide"),
    ({"faults": [{"type": "actuator_failure", "actuator": "reaction_wheels", "index": 7,
                  "time_s": 10}]}, "faults[0].index", "no actuator 7"),
    ({"faults": [{"type": "actuator_failure", "actuator": "cmg", "index": 0, "time_s": 1}]},
     "faults[0].actuator", "no cmg"),
    ({"faults": [{"type": "sensor_outage", "sensor": "star_tracker", "start_s": 5,
                  "end_s": 9}]}, "faults[0].sensor", "no sensor"),
    ({"faults": [{"type": "sensor_outage", "sensor": "x", "start_s": 5}]}, "faults[0]",
     "needs end_s"),
    ({"hardware": [{"actuator": "reaction_wheels", "delay_samples": -1}]},
     "hardware[0].delay_samples", ""),
    ({"hardware": [{"actuator": "reaction_wheels", "modulation": "pwm"}]},
     "hardware[0].modulation", "for thrusters"),
    ({"hardware": [{"actuator": "thrusters", "lsb": 0.1}]}, "hardware[0].actuator",
     "no thrusters"),
    ({"environment": {"solar_pressure": {"area_m2": 1.0}}}, "environment.solar_pressure",
     "cp_offset_m"),
    ({"environment": {"aerodynamic": {"area_m2": -1, "cp_offset_m": [0, 0, 0.1]}}},
     "environment.aerodynamic.area_m2", ""),
    ({"estimator__navigation": "mekf"}, "sensors", "gyro"),
    ({"controller__allocator": "lsq"}, "controller.allocator", ""),
    ({"attitude": {"profile": "nadir"}}, "<top level>", "not 'attitude'"),
    ({"controller": None}, "<top level>", "a closed-loop scenario needs 'controller'"),
])
def test_bad_inputs_are_one_line_errors_naming_the_field(pd, changes, field, match):
    with pytest.raises(SpecError, match=match or None) as e:
        any_scenario_from_dict(variant(pd, **changes), "bad.yaml")
    msg = str(e.value)
    assert "\n" not in msg and "bad.yaml" in msg
    assert e.value.field is not None and e.value.field.startswith(field), e.value.field


def test_estimation_scenario_refused_by_simulate(tmp_path, capsys):
    code = main(["simulate", str(PROBLEMS / "estimation_leo_slew.yaml"), "--out",
                 str(tmp_path / "o")])
    assert code == 2 and "attopt estimate" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ loops
def test_perfect_knowledge_slew_reaches_and_holds_the_target(pd, tmp_path):
    d = variant(pd, duration_s=200)
    sc = any_scenario_from_dict(d, "pd.yaml")
    r = simulate(sc)
    after = r.t_s >= 150
    assert np.rad2deg(r.err_point_rad[after]).max() < 0.01
    assert np.rad2deg(r.err_point_rad[0]) == pytest.approx(60, abs=1e-9)
    # total angular momentum (zero at the start) is conserved by the internal wheel torques
    from attopt.dynamics.quaternion import quat_rotate_to_inertial
    H_B = np.array([np.asarray(sc.plant.momentum(x)[0]).ravel() for x in r.x])
    H_N = quat_rotate_to_inertial(r.block("q_BN"), H_B)
    assert np.abs(H_N).max() < 1e-12
    s = save_run(r, tmp_path / "out", plots=False)
    assert s["pointing_error"]["met_after_settle"] is True
    assert s["pointing_error"]["settle_time_s"] < 150
    js = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert js["controller_time"]["mrp_feedback"]["calls"] == 2001
    head = (tmp_path / "out" / "history.csv").read_text().splitlines()[0].split(",")
    assert {"t_s", "q_BN_w", "omega_B_x_rad_s", "h_w_4_Nms", "u_tau_w_1_Nm"} <= set(head)


@pytest.mark.parametrize("allocator", ["qp", "pinv", "qp_failure", "pinv_failure_at_start"])
def test_fast_path_equals_the_python_loop(pd, allocator):
    # a saturated slew (the QP allocator's answer is not the pseudo-inverse: those periods
    # must go through Python) with wheels near their momentum limit, gravity gradient acting
    # (time-dependent plant); the fast path must reproduce the Python loop period by period
    from attopt.simulation.build import make_loop
    at_start = allocator.endswith("_at_start")
    failure = "_failure" in allocator
    allocator = allocator.split("_")[0]
    d = variant(pd, duration_s=120, controller__allocator=allocator,
                environment={"gravity_gradient": True},
                actuators__0__max_momentum_Nms=0.35, output__record_rate_hz=10,
                output__settle_s=60)
    if failure:         # the fast path flies around the failure and the reconfiguration
        d["faults"] = [{"type": "actuator_failure", "actuator": "reaction_wheels", "index": 2,
                        "time_s": 30.05, "detection_delay_s": 0.5}]
    if at_start:        # failed and known at t = 0 (the reconfiguration is due at period 0)
        d["faults"] = [{"type": "actuator_failure", "actuator": "reaction_wheels", "index": 1,
                        "time_s": 0.0, "detection_delay_s": 0.0}]
    sc = any_scenario_from_dict(d, "fast.yaml")
    fast = simulate(sc)
    loop = make_loop(sc)
    loop.fast_path = False
    slow = loop.run(sc.duration_s)
    fp = fast.counters["fast_path"]
    assert fp["used"] and slow.counters["fast_path"]["periods"] == 0
    if at_start:        # one segment after the reconfiguration at period 0
        assert fp["segments"] == 1 and fast.faults == slow.faults
        assert fp["periods"] > 0.8 * fast.counters["loop_periods"]
    elif failure:       # compiled before the failure (at 30.05 s, period 300), between it and
        # the reconfiguration (30.55 s) and after it: three segments, Python at the events
        assert fp["segments"] == 3 and fast.faults == slow.faults
        assert fp["periods"] > 0.8 * fast.counters["loop_periods"]
    else:
        assert fp["periods"] > 0.8 * fast.counters["loop_periods"]
    if allocator == "qp":
        assert fp["rejected"] > 0 and slow.counters["allocation_saturated"] > 0
    assert slow.counters["hardware_saturated_periods"]["wheels"] > 0 or allocator == "qp"
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.u, slow.u, rtol=0, atol=1e-14)
    np.testing.assert_allclose(fast.torque_cmd_B, slow.torque_cmd_B, rtol=0, atol=1e-13)
    for key in ("hardware_saturated_periods", "allocation_saturated", "loop_periods"):
        assert fast.counters[key] == slow.counters[key]
    assert len(fast.controller_time_s["mrp_feedback"]) == len(slow.controller_time_s[
        "mrp_feedback"])
    assert np.abs(fast.block("h_w")).max() > 0.3          # the momentum limit was in play


def test_solar_pressure_follows_the_sun_along_the_run_with_eclipse(pd):
    # the SRP torque of a scenario uses the Sun model along the run and the orbit's cylindrical
    # Earth shadow, against the numpy models of attopt.environment.sun and the flat-plate
    # closed form -P A (1 + rho) nu r_cp x s_B
    from attopt.dynamics.quaternion import quat_rotate_to_body
    from attopt.environment.sun import shadow_fraction
    d = variant(pd, duration_s=3 * 86400, output__settle_s=10, simulation__rate_hz=1,
                controller__rate_hz=1, simulation__max_step_s=1.0, output__record_rate_hz=1,
                orbit__epoch_jd=2461023.5,
                environment={"solar_pressure": {"area_m2": 2.0, "cp_offset_m": [0.1, -0.05, 0.2],
                                                "reflectivity": 0.4}})
    sc = any_scenario_from_dict(d, "srp.yaml")
    env = sc.environment
    ext = {e.name: e for e in sc.plant.external}["solar_pressure"]
    t = np.r_[np.linspace(0, 2 * 5736.0, 997), 86400 * np.array([0.5, 1.3, 2.7, 3.0])]
    r_N, _ = env.orbit.state(t)
    nu = shadow_fraction(r_N, env.sun.position_N(t), "cylindrical")
    assert 0.2 < np.mean(nu[:997] == 0) < 0.5            # this orbit has eclipses
    q = quat_from_axis_angle([0.3, -1.0, 0.5], 1.1)
    rcp = np.array([0.1, -0.05, 0.2])
    for ti, nui in zip(t, nu):
        s_B = quat_rotate_to_body(q, env.sun.direction_N(ti))
        T_ref = np.cross(rcp, -1361.0 / 299792458.0 * 2.0 * 1.4 * nui * s_B)
        T = np.asarray(ext.fn(q, np.zeros(3), ti)).ravel()
        assert np.linalg.norm(T - T_ref) <= 1e-6 * np.linalg.norm(np.cross(rcp, 1.3e-5 * s_B))
    # the Sun moved by ~3 deg over the three days: the t = 0 direction would be off by that
    c = env.sun.direction_N(0.0) @ env.sun.direction_N(3 * 86400.0)
    assert np.arccos(c) > 0.04


def test_fast_path_not_taken_where_the_loop_body_is_not_closed_form():
    from attopt.simulation.build import make_loop
    d = _load("sim_rw_slew_wheel_failure.yaml")
    sc = any_scenario_from_dict(variant(d, duration_s=2, faults=None, output__settle_s=1),
                                "mekf.yaml")
    r = make_loop(sc).run(2.0)
    assert not r.counters["fast_path"]["used"]
    assert "navigation" in r.counters["fast_path"]["reason"]


def _farrenkopf_bound(sc, K, P):
    st = sc.sensors["star_tracker"]
    g = sc.gyro
    dt = 1.0 / st.rate_hz
    sig = [farrenkopf_steady_state(s, g.arw_rad_sqrt_s, g.rrw_rad_s_sqrt_s, dt).sigma_att_pre_rad
           for s in (st.sigma_cross_rad, st.sigma_cross_rad, st.sigma_roll_rad)]
    sc2 = g.arw_rad_sqrt_s ** 2 * P / (2 * K / 4)
    return float(np.sqrt(np.sum(np.square(sig)) + 3 * sc2))


def test_mekf_pointing_stays_inside_the_bound_from_the_sensor_noise():
    d = _load("sim_rw_slew_wheel_failure.yaml")
    d = variant(d, faults=None, hardware=None, duration_s=120, output__settle_s=40,
                manoeuvre={"type": "hold", "target": {"attitude": {"quaternion": [0, 0, 0, 1]}}})
    d["actuators"][0].pop("viscous_friction_Nms")
    d["actuators"][0].pop("coulomb_friction_Nm")
    sc = any_scenario_from_dict(d, "mekf.yaml")
    s_bound = _farrenkopf_bound(sc, d["controller"]["pd"]["K_Nm"], d["controller"]["pd"]["P_Nms"])
    assert 8 * ARCSEC < s_bound < 20 * ARCSEC          # ~12 arcsec for these sensors
    r = simulate(sc)
    e = r.err_point_rad[r.t_s >= 40]
    assert e.max() < 3 * s_bound
    assert np.sqrt(np.mean(e ** 2)) < 1.5 * s_bound
    # and the estimate is consistent with the filter's own 3 sigma most of the time
    ee = r.err_est_rad[r.t_s >= 40]
    s3 = 3 * np.linalg.norm(r.sigma_att_rad[r.t_s >= 40], axis=1)
    assert np.mean(ee <= s3) > 0.9


@pytest.mark.slow
@pytest.mark.parametrize("gyro_hz", [10.0, 2.0])
def test_closed_loop_mekf_is_consistent_over_a_monte_carlo(gyro_hz):
    # slew + hold with gyro + star tracker + MEKF, 5 seeds; the normalised estimation errors
    # (per body axis, e_i / sigma_i, errors and sigmas at the loop epochs, recorded at 10 Hz)
    # pooled over seeds and time after 10 s: (a) their mean squared sum (NEES with the
    # diagonal of P) inside the two-sided 99 % chi-square band of 3 x 5 degrees of freedom
    # (one independent sample per seed: conservative, the time average only narrows it),
    # (b) the RMS per axis within 20 % of 1. With the gyro slower than the loop (2 Hz in a
    # 10 Hz loop) this needs the estimate extrapolated to the loop epoch: handing out the state
    # of the last gyro sample gave a NEES of 4e4 (error ~60 x sigma) over the same runs.
    from scipy.stats import chi2

    from attopt.sensors.base import rotvec_from_quat
    d = _load("sim_rw_slew_wheel_failure.yaml")
    d = variant(d, faults=None, hardware=None, duration_s=100, output__settle_s=10,
                sensors__gyro__rate_hz=gyro_hz)
    n = 5
    Z, ratio = [], []
    for seed in range(n):
        r = simulate(any_scenario_from_dict(variant(d, seed=seed), "mc.yaml"))
        ratio.append(summarise(r)["estimation_error"]["rms_over_total_sigma"])
        ok = r.t_s >= 10
        dth = rotvec_from_quat(quat_mul(quat_conj(r.q_est_BN[ok]), r.block("q_BN")[ok]))
        Z.append(dth / r.sigma_att_rad[ok])
        np.testing.assert_allclose(np.linalg.norm(dth, axis=1), r.err_est_rad[ok], atol=1e-12)
    Z = np.vstack(Z)
    nees = np.mean(np.sum(Z ** 2, axis=1))
    assert chi2.ppf(0.005, 3 * n) / n < nees < chi2.ppf(0.995, 3 * n) / n
    np.testing.assert_allclose(np.sqrt(np.mean(Z ** 2, axis=0)), 1.0, atol=0.2)
    # the summary's consistency figure (error angle RMS / sqrt(trace P_aa)), seed-averaged
    assert np.mean(ratio) == pytest.approx(1.0, abs=0.2)


@pytest.mark.slow
def test_wheel_failure_still_converges_with_three_wheels():
    sc = load_any_scenario(PROBLEMS / "sim_rw_slew_wheel_failure.yaml")
    r = simulate(sc)
    s = summarise(r)
    assert s["pointing_error"]["met_after_settle"] is True          # 0.01 deg after 150 s
    u = r.input_block("tau_w")
    assert np.all(u[r.t_s > 20.05, 0] == 0.0)                        # the failed motor
    assert np.abs(u[r.t_s > 25, 1:]).max() > 1e-3                     # the other three work
    kinds = [f["type"] for f in s["faults"]]
    assert kinds == ["actuator_failure", "reconfiguration"]
    assert s["faults"][1]["time_s"] == pytest.approx(20.5)


def test_bdot_detumbles_below_0p1_deg_s_in_bounded_time():
    d = variant(_load("sim_detumble_bdot.yaml"), duration_s=3000, output__settle_s=2000)
    r = simulate(any_scenario_from_dict(d, "bdot.yaml"))
    w = np.rad2deg(np.linalg.norm(r.block("omega_B"), axis=1))
    assert w[0] == pytest.approx(9.85, abs=0.01)
    first = r.t_s[np.argmax(w < 0.1)]
    assert np.any(w < 0.1) and first < 2500
    # and it stays at B-dot's terminal rate (about twice the orbit rate, 0.13 deg/s) after
    assert w[r.t_s > first].max() < 0.25
    # kinetic energy only decreases on average: over each 500 s window
    E = np.array([0.5 * wi @ np.diag([0.035, 0.036, 0.008]) @ wi
                  for wi in r.block("omega_B")[::500]])
    assert np.all(np.diff(E[:4]) < 0)


@pytest.mark.slow
def test_momentum_dumping_keeps_wheel_momenta_bounded():
    # two orbits of nadir pointing under a body-fixed disturbance whose component along the
    # orbit normal (-y_B, the axis the body turns about) accumulates in the wheels
    d = _load("sim_nadir_dumping.yaml")
    d = variant(d, duration_s=11400, controller__rate_hz=0.5, simulation__rate_hz=0.5,
                simulation__max_step_s=0.1, output__record_rate_hz=0.5, sensors=None,
                estimator={"navigation": "truth"},
                environment__disturbance_Nm=[1e-5, 4e-5, -1e-5],
                initial__wheel_momentum_Nms=[0, 0, 0, 0],
                controller__momentum_dumping__rate_hz=0.5)
    with_d = simulate(any_scenario_from_dict(d, "dump.yaml"))
    no_d = simulate(any_scenario_from_dict(variant(d, controller__momentum_dumping=None),
                                           "nodump.yaml"))
    A = with_d.extra["scenario"].problem.actuators[0].spec.axes_B

    def hnorm(r, orbit):
        sel = (r.t_s >= orbit * 5700) & (r.t_s < (orbit + 1) * 5700)
        return np.linalg.norm(r.block("h_w")[sel] @ A.T, axis=1).max()
    # without dumping the orbit-normal disturbance accumulates: 4e-5 N m x 5700 s per orbit
    grow = hnorm(no_d, 1) - hnorm(no_d, 0)
    assert grow > 0.7 * 4e-5 * 5700
    # with dumping the momentum stays bounded: the second orbit's peak within 20 % of the
    # first's (the field geometry differs from orbit to orbit), a tenth of the undumped one
    assert hnorm(with_d, 1) < 1.2 * hnorm(with_d, 0)
    assert hnorm(with_d, 1) < 0.1 * hnorm(no_d, 1)
    assert with_d.extra["scenario"].model.controller.momentum_dumping is not None


def test_cli_simulate_writes_results(pd, tmp_path, capsys):
    d = variant(pd, duration_s=60, output__settle_s=30, output__pointing_requirement_deg=None)
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    out = tmp_path / "res"
    assert main(["simulate", str(f), "--out", str(out), "-q"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"history.csv", "history.npz", "summary.json", "pointing.png", "actuators.png",
            "rates.png", "estimation.png", "timing.png", "sky.png"} <= names
    assert main(["simulate", str(f), "--out", str(out)]) == 2          # taken, no --force
    assert "--force" in capsys.readouterr().err
    assert main(["check", str(f)]) == 0
    d = variant(d, controller__pd__K_Nm="fast")
    f.write_text(yaml.safe_dump(d))
    assert main(["check", str(f)]) == 2


def test_run_save_and_cli_animate(pd, tmp_path, monkeypatch):
    from attopt.plots import sky
    d = variant(pd, duration_s=20, output__settle_s=10, output__pointing_requirement_deg=None)
    r = simulate(any_scenario_from_dict(d, "s.yaml"))
    s = r.save(tmp_path / "a", plots=False)
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["history.csv",
                                                                  "history.npz", "summary.json"]
    assert s["duration_s"] == 20 and "plots" not in s
    with pytest.raises(SpecError, match="--force|force|not empty"):
        r.save(tmp_path / "a", plots=False)
    assert r.save(tmp_path / "a", plots=False, force=True)["duration_s"] == 20
    # --animate hands the run's attitude history and panels to the house animate_attitude
    seen = {}

    def fake(stem, t, q, **kw):
        seen.update(t=t, q=q, **kw)
        return None                                     # "no writer": nothing written
    monkeypatch.setattr(sky, "animate_attitude", fake)
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    assert main(["simulate", str(f), "--out", str(tmp_path / "b"), "-q", "--animate"]) == 0
    np.testing.assert_allclose(seen["t"], np.arange(201) * 0.1, atol=1e-12)
    assert seen["q"].shape == (201, 4) and np.allclose(np.linalg.norm(seen["q"], axis=1), 1)
    assert [p[0] for p in seen["panels"]] == ["pointing error", "body rate", "tau_w / limit",
                                              "h_w"]
    js = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert js["animation"] is None and "sky.png" in js["plots"]


def test_run_animation_file_is_written(pd, tmp_path):
    from attopt.plots.sky import animation_writer
    if animation_writer() is None:
        pytest.skip("no matplotlib animation writer (ffmpeg or pillow)")
    from attopt.plots.simulation import animate_run
    d = variant(pd, duration_s=5, output__settle_s=2, output__pointing_requirement_deg=None)
    r = simulate(any_scenario_from_dict(d, "s.yaml"))
    p = animate_run(r, tmp_path, frames=4, fps=4)
    assert p.exists() and p.stat().st_size > 0 and p.stem == "animation"


def test_requirement_missed_is_exit_1_with_results(pd, tmp_path):
    d = variant(pd, duration_s=60, output__settle_s=30)        # 0.01 deg not met after 30 s
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    assert main(["simulate", str(f), "--out", str(tmp_path / "r"), "--no-plots", "-q"]) == 1
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["pointing_error"]["met_after_settle"] is False


def test_simulation_scenario_from_yaml_refuses_estimation():
    with pytest.raises(SpecError, match="attopt estimate"):
        SimulationScenario.from_yaml(PROBLEMS / "estimation_nadir_sun_mag.yaml")


# ------------------------------------------------------------------ NMPC in the loop
def _nmpc_scenario(**changes):
    d = variant(_load("sim_rw_slew_nmpc.yaml"), **changes)
    return any_scenario_from_dict(d, "nmpc.yaml")


def test_nmpc_slew_with_mekf_meets_its_requirement():
    sc = _nmpc_scenario(duration_s=80, output__settle_s=40)
    r = simulate(sc)
    s = summarise(r)
    assert s["pointing_error"]["met_after_settle"] is True           # 0.02 deg after 40 s
    assert s["counters"]["nmpc"]["statuses"] == {"solved": 161}
    assert s["counters"]["fallbacks"]["nmpc"] == 0
    # the summary says which solver and QP engine flew (auto: C where a compiler is found)
    from attopt.mpc.nmpc.compiled import have_compiler
    assert s["counters"]["nmpc"]["solver"] == "rti"
    assert s["counters"]["nmpc"]["qp_backend"] == ("c" if have_compiler() else "daqp")
    assert np.abs(r.input_block("tau_w")).max() <= 0.1 + 1e-12


def test_nmpc_failure_mid_run_falls_back_and_is_counted():
    # a QP backend that fails on NMPC steps 20..23 (t = 9.5 ... 11 s): the controller applies
    # its shifted plan (then its safe law), flags the steps and the loop counts them
    import dataclasses

    from attopt.mpc.nmpc import register_backend
    from attopt.mpc.nmpc.qp import make_engine
    from attopt.mpc.nmpc.spec import QPBackend
    from attopt.simulation.build import make_loop

    class Failing:
        def __init__(self, form, spec):
            self.inner = make_engine(form, spec, QPBackend.DAQP)
            self.calls = 0

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def prepare(self, *a, **k):
            return self.inner.prepare(*a, **k)

        def feedback(self, *a, **k):
            r = self.inner.feedback(*a, **k)
            self.calls += 1
            if 20 <= self.calls < 24:
                return dataclasses.replace(r, ok=False, detail="injected failure")
            return r

    register_backend("test_failing", Failing)
    sc = _nmpc_scenario(duration_s=60, output__settle_s=40,
                        controller__nmpc__solver__qp_backend="daqp")
    from attopt.simulation import nmpc as nm
    loop = make_loop(sc)
    ctrl = loop.controllers[0]
    ctrl.nmpc = nm.nmpc_controller(sc, sc.model.controller, None, backend="test_failing").nmpc
    r = loop.run(sc.duration_s)
    c = ctrl.counters()
    assert c["failures"] == 4 and c["fallbacks"] == 4
    assert c["statuses"]["qp_failed"] == 4
    assert r.counters["fallbacks"]["nmpc"] == 4
    # and the slew still completes
    assert np.rad2deg(r.err_point_rad[-1]) < 0.02


def test_cmg_slew_converges_away_from_singular_gimbal_sets():
    sc = load_any_scenario(PROBLEMS / "sim_cmg_slew.yaml")
    r = simulate(sc)
    s = summarise(r)
    assert s["pointing_error"]["met_after_settle"] is True             # 0.01 deg after 115 s
    assert s["cmg"]["min_singularity_measure"] > 0.3
    assert np.abs(r.input_block("delta_dot")).max() <= np.deg2rad(30) + 1e-12
    # CMG momentum exchange: total angular momentum conserved (no external torque)
    from attopt.dynamics.quaternion import quat_rotate_to_inertial
    H_N = quat_rotate_to_inertial(r.block("q_BN")[::50], np.array(
        [np.asarray(sc.plant.momentum(x)[0]).ravel() for x in r.x[::50]]))
    assert np.abs(H_N - H_N[0]).max() < 1e-9


# ------------------------------------------------------------------ every sensor model
def test_every_sensor_model_of_the_package_is_exposed_in_scenarios():
    import importlib
    import inspect
    import pkgutil

    import attopt.sensors as pkg
    from attopt.scenario import schema as S
    exposed = set(S.EXTRA_SENSOR_CLASSES.values())
    from attopt.sensors.gyro import GyroSpec
    from attopt.sensors.star_tracker import StarTracker
    exposed |= {GyroSpec, StarTracker}
    found = set()
    for mod in pkgutil.iter_modules(pkg.__path__):
        m = importlib.import_module(f"attopt.sensors.{mod.name}")
        for _, cls in inspect.getmembers(m, inspect.isclass):
            if cls.__module__ == m.__name__ and callable(getattr(cls, "measure", None)):
                found.add(cls)
    from attopt.sensors.base import Sensor         # the protocol itself
    from attopt.sensors.gyro import Gyro           # the stateful wrapper of GyroSpec
    missing = {c.__name__ for c in found - exposed - {Gyro, Sensor}}
    assert not missing, f"sensor models not reachable from a scenario: {missing}"


def test_estimation_scenario_flies_every_sensor_model():
    from attopt.scenario import schema as S
    from attopt.scenario.loader import scenario_from_dict
    from attopt.scenario.run import run_scenario
    d = _load("estimation_leo_slew.yaml")
    d["sensors"]["extra"] = [{"type": t, "rate_hz": 1} for t in S.EXTRA_SENSOR_MODELS]
    d = variant(d, duration_s=60, output__settle_s=30)
    r = run_scenario(scenario_from_dict(d, "all.yaml"))
    assert set(S.EXTRA_SENSOR_MODELS) <= set(r.sensors)
    # the vector and quaternion outputs reach the filter
    assert r.sensors["magnetometer_full"]["accepted"] == 60
    assert r.sensors["gps_attitude"]["accepted"] > 0
    for n in ("scanning_horizon", "sun_presence"):
        assert len(r.sensors[n]["valid"]) == 60
    bad = copy.deepcopy(d)
    bad["sensors"]["extra"][0]["sigma_a"] = 1e-6
    with pytest.raises(SpecError, match="sigma_A") as e:
        scenario_from_dict(bad, "bad.yaml")
    assert "sensors.extra[0]" in e.value.field
    bad = copy.deepcopy(d)
    bad["sensors"]["extra"][0]["sigma_A"] = -1e-6
    with pytest.raises(SpecError) as e:
        scenario_from_dict(bad, "bad.yaml")
    assert "sensors.extra[0]" in e.value.field and "sigma_A" in e.value.field


# ------------------------------------------------------------------ the documented schema
def test_scenario_schema_doc_is_generated_from_the_models():
    from attopt.scenario import schema as S
    text = (ROOT / "docs" / "scenario-schema.md").read_text()
    assert text == S.schema_markdown(), ("docs/scenario-schema.md is stale: regenerate it "
                                         "with python -m attopt.scenario.schema")


def test_every_scenario_key_is_documented_and_every_documented_key_exists():
    from attopt.scenario import schema as S
    for title, name in S._SECTIONS:
        model = getattr(S, name)
        docs = S.KEY_DOCS[name]
        assert set(docs) == set(model.model_fields), (name, set(docs) ^ set(model.model_fields))
        assert all(docs.values()), name
    documented = {n for _, n in S._SECTIONS}
    import pydantic
    models = {n for n in dir(S) if isinstance(getattr(S, n), type)
              and issubclass(getattr(S, n), pydantic.BaseModel)
              and getattr(S, n).__module__ == S.__name__ and not n.startswith("_")}
    assert models - documented == set(), models - documented


def test_closed_loop_scenario_refused_by_estimate(tmp_path, capsys):
    code = main(["estimate", str(PROBLEMS / "sim_rw_slew_pd.yaml"), "--out",
                 str(tmp_path / "o")])
    assert code == 2 and "attopt simulate" in capsys.readouterr().err


def test_slew_tracking_scenario_flies_the_optimal_slew():
    import dataclasses

    from attopt.mpc.slew import solve
    from attopt.problem.spec import SolverOptions
    from attopt.simulation.build import make_loop
    d = variant(_load("sim_rw_slew_pd.yaml"), controller__type="slew_tracking",
                controller__pd={"K_Nm": 4.0, "P_Nms": 8.0}, duration_s=80,
                actuators__0__saturation_speed_rpm=None,
                output__settle_s=60, output__pointing_requirement_deg=None)
    sc = any_scenario_from_dict(d, "track.yaml")
    sol = solve(dataclasses.replace(sc.problem, solver=SolverOptions(intervals=40,
                                                                     multistart=1)))
    r = make_loop(sc, solution=sol).run(sc.duration_s)
    T = sol.final_time_s
    assert 5 < T < 60
    # the error is relative to the optimal trajectory: small along it, and the target reached
    assert np.rad2deg(r.err_point_rad[r.t_s <= T]).max() < 1.0
    q_t = sc.problem.final.attitude.q_BN
    from attopt.dynamics.quaternion import quat_conj, quat_mul
    dq = quat_mul(quat_conj(q_t), r.block("q_BN")[-1])
    assert np.rad2deg(2 * np.arctan2(np.linalg.norm(dq[:3]), abs(dq[3]))) < 0.01


def test_sensor_outage_and_gyro_bias_jump_are_injected():
    d = _load("sim_rw_slew_wheel_failure.yaml")
    d = variant(d, hardware=None, duration_s=120, output__settle_s=100,
                output__pointing_requirement_deg=None,
                manoeuvre={"type": "hold", "target": {"attitude": {"quaternion": [0, 0, 0, 1]}}},
                faults=[{"type": "sensor_outage", "sensor": "star_tracker", "start_s": 30,
                         "end_s": 60},
                        {"type": "gyro_bias_jump", "time_s": 20, "delta_deg_h": [0, 0, 30]}])
    sc = any_scenario_from_dict(d, "faults.yaml")
    from attopt.simulation.build import make_loop
    loop = make_loop(sc)
    r = loop.run(sc.duration_s)
    st = r.extra["navigation"]["star_tracker"]
    assert st["in_outage"] == 60                       # 30 s at 2 Hz
    sig = np.linalg.norm(r.sigma_att_rad, axis=1)
    i30, i59, i90 = (np.searchsorted(r.t_s, x) for x in (30.0, 59.9, 90.0))
    assert sig[i59] > 2 * sig[i30]                     # the filter knows it is coasting
    assert sig[i90] < 0.5 * sig[i59]                    # and recovers
    # the bias estimate moves towards the 30 deg/h step about z once the tracker is back (at
    # the filter's bias bandwidth, which its small rate random walk keeps slow: a jump is
    # not in its model)
    b_true = loop.navigation.true_bias_B(120.0)
    b_est = loop.navigation.mekf.bias_B
    step = np.deg2rad(30 / 3600)
    assert 0.4 * step < b_est[2] - sc.gyro.bias0_rad_s[2] < 1.2 * step
    assert b_true[2] - sc.gyro.bias0_rad_s[2] == pytest.approx(np.deg2rad(30 / 3600), rel=1e-6,
                                                               abs=np.deg2rad(1 / 3600))
    assert [f["type"] for f in r.faults] == ["sensor_outage", "gyro_bias_jump"]


@pytest.mark.slow
def test_nmpc_wheel_failure_scenario_still_converges():
    sc = load_any_scenario(PROBLEMS / "sim_rw_slew_nmpc_wheel_failure.yaml")
    r = simulate(sc)
    s = summarise(r)
    assert s["pointing_error"]["met_after_settle"] is True          # 0.02 deg after 100 s
    assert np.all(r.input_block("tau_w")[r.t_s > 8.05, 0] == 0.0)
    assert s["counters"]["nmpc"]["statuses"].get("solved", 0) == s["counters"]["nmpc"]["steps"]


def _thruster_pd(mib_Ns):
    """The PD slew flown by the 12 thrusters of problems/thruster_min_propellant.yaml, PWM."""
    thr = read_yaml(PROBLEMS / "thruster_min_propellant.yaml")["actuators"]
    thr[0]["min_impulse_bit_Ns"] = mib_Ns
    d = variant(_load("sim_rw_slew_pd.yaml"), duration_s=2, output__settle_s=1,
                actuators=thr, controller__allocator="qp")
    d["hardware"] = [{"actuator": "thrusters", "modulation": "pwm"}]
    d["initial"].pop("wheel_momentum_Nms", None)
    return d


def test_pwm_minimum_pulse_longer_than_the_loop_period_is_refused_at_load():
    # 0.05 N s on 1 N thrusters is a 0.05 s pulse: fits the 0.1 s loop period; 0.2 does not
    any_scenario_from_dict(_thruster_pd(0.05), "mib.yaml")
    with pytest.raises(SpecError) as e:
        any_scenario_from_dict(_thruster_pd(0.2), "mib.yaml")
    assert e.value.field == "hardware[0].modulation" and "0.2 s" in str(e.value)
