"""The ``flight_software`` section of a closed-loop scenario: the controllers and the allocator
use its spacecraft and actuator models, the truth (dynamics, hardware, sensors) the top-level
ones. Without the section, or with it equal to the truth, the run is the same to the bit."""
import copy
from pathlib import Path

import numpy as np
import pytest

from attopt.errors import SpecError
from attopt.problem.yaml_io import read_yaml
from attopt.scenario.loader import any_scenario_from_dict
from attopt.simulation.build import make_loop
from attopt.simulation.run import simulate
from yaml_variants import variant

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def _doc(name="sim_rw_slew_pd.yaml", **changes):
    d = read_yaml(PROBLEMS / name)
    return variant(d, duration_s=40, output__settle_s=20, **changes)


def _with_fsw(d, **fsw):
    d = copy.deepcopy(d)
    d["flight_software"] = fsw
    return d


def test_flight_software_equal_to_the_truth_changes_nothing():
    d = _doc()
    a = simulate(any_scenario_from_dict(d, "a.yaml"))
    b = simulate(any_scenario_from_dict(_with_fsw(d, spacecraft=d["spacecraft"],
                                                  actuators=d["actuators"]), "b.yaml"))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)


def test_controller_and_allocator_use_the_flight_models_the_truth_its_own():
    d = _doc()
    J_true = np.asarray(d["spacecraft"]["inertia_kg_m2"], float)
    fs_sc = copy.deepcopy(d["spacecraft"])
    fs_sc["inertia_kg_m2"] = (1.2 * J_true).tolist()          # the FSW believes +20 %
    fs_act = copy.deepcopy(d["actuators"])
    fs_act[0]["max_torque_Nm"] = 0.08                          # and weaker wheels (0.1 true)
    sc = any_scenario_from_dict(_with_fsw(d, spacecraft=fs_sc, actuators=fs_act), "f.yaml")
    np.testing.assert_array_equal(sc.problem.body.inertia_kg_m2, J_true)
    np.testing.assert_allclose(sc.flight_problem.body.inertia_kg_m2, 1.2 * J_true)
    loop = make_loop(sc)
    pd = loop.controllers[0]
    np.testing.assert_allclose(pd.I, 1.2 * J_true)
    assert np.all(np.asarray(loop.allocation.spec.max_torque_Nm) == 0.08)
    hw = dict((name, h) for _, part, h in loop.hardware.items for name in [part.name])
    assert np.all(np.asarray(hw["wheels"].spec.max_torque_Nm) == 0.1)
    assert loop.plant is sc.plant                              # the truth integrates the truth
    # the run is a different one (the allocator caps commands at 0.08, the truth gives them)
    r0 = simulate(any_scenario_from_dict(d, "t.yaml"))
    r1 = simulate(sc)
    assert np.abs(r1.u).max() <= 0.08 + 1e-12 < np.abs(r0.u).max()


def test_nmpc_predicts_with_the_flight_plant():
    d = read_yaml(PROBLEMS / "sim_rw_slew_nmpc.yaml")
    fs_sc = copy.deepcopy(d["spacecraft"])
    J = np.asarray(fs_sc["inertia_kg_m2"], float)
    J_fsw = J.copy()
    J_fsw[2, 2] *= 0.8                             # one principal moment off (a uniform scale
    fs_sc["inertia_kg_m2"] = J_fsw.tolist()        # would leave J^-1 (w x J w) unchanged)
    sc = any_scenario_from_dict(_with_fsw(d, spacecraft=fs_sc), "n.yaml")
    ctl = make_loop(sc).controllers[0].nmpc
    assert ctl.plant is sc.flight_plant and ctl.plant is not sc.plant
    x = np.r_[0, 0, 0, 1.0, 0.01, -0.02, 0.03, np.zeros(sc.plant.n_x - 7)]
    u = np.zeros(sc.plant.n_u)
    f_true = np.asarray(sc.plant.ode(x, u, 0.0)).ravel()
    f_fsw = np.asarray(ctl.plant.ode(x, u, 0.0)).ravel()
    assert not np.allclose(f_true[4:7], f_fsw[4:7])           # the gyroscopic term differs


def test_flight_actuator_sets_must_match_the_truth():
    d = _doc()
    three = copy.deepcopy(d["actuators"])
    assert three[0]["preset"] == "pyramid4"
    three[0]["preset"] = "orthogonal3"              # 3 wheels believed, 4 flown
    with pytest.raises(SpecError) as e:
        any_scenario_from_dict(_with_fsw(d, actuators=three), "m.yaml")
    assert e.value.field == "flight_software.actuators"


def test_bad_flight_inertia_names_the_flight_field():
    d = _doc()
    bad = copy.deepcopy(d["spacecraft"])
    bad["inertia_kg_m2"] = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 5.0]]   # triangle inequality fails
    with pytest.raises(SpecError) as e:
        any_scenario_from_dict(_with_fsw(d, spacecraft=bad), "bad.yaml")
    assert (e.value.field or "").startswith("flight_software.spacecraft"), e.value.field


def test_estimation_scenario_refuses_flight_software():
    d = read_yaml(PROBLEMS / "estimation_leo_slew.yaml")
    d["flight_software"] = {}
    with pytest.raises(SpecError, match="flight_software"):
        any_scenario_from_dict(d, "e.yaml")


def test_sky_plot_draws_the_nmpc_keep_out_cones(tmp_path):
    """The plots read the cones from the parsed NMPC spec (unit vectors, rad)."""
    from attopt.plots.simulation import _keep_out
    from attopt.simulation.run import save_run
    d = read_yaml(PROBLEMS / "sim_rw_slew_nmpc.yaml")
    d = variant(d, duration_s=4, output__settle_s=2)
    d["controller"]["nmpc"]["constraints"] = {"keep_out": [
        {"boresight_B": [0, 0, 2.0], "direction_N": [0, 1.0, 0], "half_angle_deg": 20,
         "name": "sun"}]}
    sc = any_scenario_from_dict(d, "ko.yaml")
    (c,) = _keep_out(sc)
    assert c.name == "sun" and c.half_angle_rad == pytest.approx(np.deg2rad(20))
    np.testing.assert_allclose(c.boresight_B, [0, 0, 1])
    save_run(simulate(sc), tmp_path / "o", plots=True)
    assert (tmp_path / "o" / "sky.png").stat().st_size > 1000
