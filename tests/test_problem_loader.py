"""YAML problems: every shipped file loads; every bad-input case gets a clear message."""
import copy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from attopt.cli.check import detect_kind

from attopt.errors import InfeasibleError, SpecError
from attopt.problem.loader import load_problem, problem_from_dict
from attopt.problem.yaml_io import parse_yaml

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = sorted((ROOT / "problems").glob("*.yaml"))
SLEW_PROBLEMS = [p for p in PROBLEMS  # the slew problems among the shipped files, by content
                 if detect_kind(yaml.safe_load(p.read_text())).name == "problem"]
BASE = yaml.safe_load((ROOT / "problems" / "b1a_symmetric_180.yaml").read_text())


def _err(mod):
    d = copy.deepcopy(BASE)
    mod(d)
    with pytest.raises(SpecError) as info:
        problem_from_dict(d, "bad.yaml")
    return info.value


@pytest.mark.parametrize("path", SLEW_PROBLEMS, ids=lambda p: p.name)
def test_shipped_problems_load(path):
    p = load_problem(path)
    assert p.name and p.source == str(path)
    assert p.plant().n_x >= 7


def test_loaded_values_are_si():
    p = load_problem(ROOT / "problems" / "keep_out_sun.yaml")
    assert p.cones[0].half_angle_rad == pytest.approx(np.radians(30))
    np.testing.assert_allclose(p.final.attitude.q_BN, [np.sin(np.pi / 3), 0, 0, np.cos(np.pi / 3)])
    r = load_problem(ROOT / "problems" / "rate_limited.yaml").rate_limit
    np.testing.assert_allclose(r.max_rad_s, np.radians(1.0))


CASES = [
    # (modification, exception type, every fragment expected in the message)
    (lambda d: d["spacecraft"].update(inertai=1), SpecError,
     ["bad.yaml", "spacecraft", "unknown key 'inertai'", "did you mean 'inertia_kg_m2'"]),
    (lambda d: d.update(objectiv={"type": "minimum_time"}), SpecError,
     ["<top level>", "did you mean 'objective'"]),
    (lambda d: d["spacecraft"].update(inertia_kg_m2="big"), SpecError,
     ["spacecraft.inertia_kg_m2", "3x3 matrix"]),
    (lambda d: d["spacecraft"].update(inertia_kg_m2=[[1, 0], [0, 1]]), SpecError,
     ["spacecraft.inertia_kg_m2", "3x3"]),
    (lambda d: d["spacecraft"].update(inertia_kg_m2=[[1, 0, 0], [0, 1, 0], [0, 0, -2]]),
     SpecError, ["spacecraft.inertia_kg_m2", "not positive definite"]),
    (lambda d: d["spacecraft"].update(inertia_kg_m2=[[1, 0.3, 0], [0, 1, 0], [0, 0, 1]]),
     SpecError, ["spacecraft.inertia_kg_m2", "not symmetric"]),
    (lambda d: d["spacecraft"].update(inertia_kg_m2=[1, 1, 5]), SpecError,
     ["triangle inequality"]),
    (lambda d: d["initial"].update(attitude={"quaternion": [0, 0, 0, 2]}), SpecError,
     ["initial.attitude.quaternion", "norm is 2", "scalar last"]),
    (lambda d: d["initial"].update(attitude={"quaternion": [0, 0, 1]}), SpecError,
     ["initial.attitude.quaternion", "at least 4"]),
    (lambda d: d["final"].update(attitude={"axis": [0, 0, 1], "angle": 180}), SpecError,
     ["final.attitude", "'angle' has no unit", "angle_deg", "angle_rad"]),
    (lambda d: d["final"].update(attitude={"axis": [0, 0, 1], "angle_deg": 10,
                                           "angle_rad": 1}), SpecError,
     ["only one of angle_deg, angle_rad"]),
    (lambda d: d["final"].update(attitude={"axis": [0, 0, 0], "angle_deg": 10}), SpecError,
     ["final.attitude.axis", "non-zero"]),
    (lambda d: d["final"].update(rate=[0, 0, 0]), SpecError,
     ["'rate' has no unit", "rate_rad_s", "rate_deg_s"]),
    (lambda d: d["actuators"][0].update(max_torque_Nm=[1, -1, 1]), SpecError,
     ["actuators[0].max_torque_Nm", "positive"]),
    (lambda d: d["actuators"][0].update(max_torque_Nm=[1, 1]), SpecError,
     ["actuators[0].max_torque_Nm", "3 numbers"]),
    (lambda d: d["actuators"][0].update(type="warp_drive"), SpecError,
     ["actuators[0]", "unknown actuator type 'warp_drive'"]),
    (lambda d: d.update(actuators=[]), SpecError, ["actuators", "at least 1"]),
    (lambda d: d["objective"].update(type="fastest"), SpecError, ["objective.type"]),
    (lambda d: d["objective"].update(final_time_s=3.0), SpecError,
     ["objective.final_time_s", "free final time"]),
    (lambda d: d["objective"].update(type="minimum_energy"), SpecError,
     ["objective.final_time_s", "needs final_time_s"]),
    (lambda d: d["solver"].update(intervals=1.5), SpecError, ["solver.intervals", "integer"]),
    (lambda d: d["solver"].update(intervals=1), SpecError, ["solver.intervals", "[2, 10000]"]),
    (lambda d: d["solver"].update(method="shooting"), SpecError, ["solver.method"]),
    (lambda d: d.pop("objective"), SpecError, ["required key 'objective' is missing"]),
    (lambda d: d.update(constraints={"keep_out": [{"name": "sun", "boresight_B": [1, 0, 0],
                                                   "direction_N": [-1, 0, 0],
                                                   "half_angle_deg": 30}]}),
     InfeasibleError, ["constraints.keep_out[0]", "final attitude", "inside keep-out",
                       "'sun'"]),
    (lambda d: d.update(constraints={"keep_in": [{"name": "ant", "boresight_B": [1, 0, 0],
                                                  "direction_N": [1, 0, 0],
                                                  "half_angle_deg": 30}]}),
     InfeasibleError, ["constraints.keep_in[0]", "final attitude", "outside keep-in"]),
    (lambda d: d.update(constraints={"keep_out": [{"name": "sun", "boresight_B": [1, 0, 0],
                                                   "direction_N": [0, 1, 0],
                                                   "half_angle": 30}]}), SpecError,
     ["'half_angle' has no unit", "half_angle_deg"]),
    (lambda d: d.update(constraints={"keep_out": [{"name": "sun", "boresight_B": [1, 0, 0],
                                                   "direction_N": [0, 1, 0],
                                                   "half_angle_deg": 190}]}), SpecError,
     ["constraints.keep_out[0].half_angle", "(0, 180)"]),
    (lambda d: (d.update(constraints={"max_rate_deg_s": 1.0}),
                d["initial"].pop("rate_rad_s"), d["initial"].update(rate_deg_s=[2, 0, 0])),
     InfeasibleError,
     ["initial.rate", "exceeds the rate limit"]),
    (lambda d: d.update(environment={"gravity_gradient": True}), SpecError,
     ["environment.gravity_gradient", "needs an orbit"]),
    (lambda d: d.update(environment={"orbit": {"altitude_km": 500, "eccentricity": 0.1}}),
     SpecError, ["environment.orbit", "circular"]),
    (lambda d: d.update(environment={"orbit": {"semi_major_axis_km": 3000}}), SpecError,
     ["environment.orbit", "inside the Earth"]),
    (lambda d: d.update(environment={"orbit": {"semi_major_axis_km": 6300}}), SpecError,
     ["environment.orbit", "inside the Earth"]),
    (lambda d: d.update(environment={"orbit": {"altitude_km": -100}}), SpecError,
     ["environment.orbit.altitude_km", "above the surface"]),
]


@pytest.mark.parametrize("mod, exc, fragments", CASES)
def test_bad_input_message(mod, exc, fragments):
    err = _err(mod)
    assert isinstance(err, exc)
    for frag in fragments:
        assert frag in str(err), f"{frag!r} not in {str(err)!r}"


def test_quaternion_within_tolerance_is_normalised():
    d = copy.deepcopy(BASE)
    d["initial"]["attitude"] = {"quaternion": [0, 0, 0.7071, 0.7071]}
    q = problem_from_dict(d).initial.attitude.q_BN
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)


def test_yaml_syntax_duplicates_and_scientific_floats():
    with pytest.raises(SpecError, match="duplicate key 'a'"):
        parse_yaml("a: 1\na: 2\n", "dup.yaml")
    with pytest.raises(SpecError, match=r"invalid YAML at line 2"):
        parse_yaml("a: [1, 2\nb: 3\n", "syn.yaml")
    assert parse_yaml("t: 1e-8") == {"t": 1e-8}
    with pytest.raises(SpecError, match="top level must be a mapping"):
        problem_from_dict([1, 2], "list.yaml")
    with pytest.raises(SpecError, match="file not found"):
        load_problem("/nonexistent/problem.yaml")


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "attopt", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_cli_check_and_bad_input_exit_codes(tmp_path):
    ok = _cli("check", str(ROOT / "problems" / "b1a_symmetric_180.yaml"), cwd=tmp_path)
    assert ok.returncode == 0 and "OK" in ok.stdout
    bad = copy.deepcopy(BASE)
    bad["spacecraft"]["inertai"] = 1
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(bad))
    r = _cli("check", str(f), cwd=tmp_path)
    assert r.returncode == 2
    assert "did you mean 'inertia_kg_m2'" in r.stderr and "Traceback" not in r.stderr
    out = tmp_path / "out"
    r = _cli("solve", str(f), "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == [f]  # nothing half-written


def test_cli_empty_file_and_unwritable_output(tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    r = _cli("check", str(empty), cwd=tmp_path)
    assert r.returncode == 2 and "the file is empty" in r.stderr
    blocker = tmp_path / "file"
    blocker.write_text("x")  # a file where the output folder's parent should be
    r = _cli("solve", str(ROOT / "problems" / "b1a_symmetric_180.yaml"), "--out",
             str(blocker / "out"), cwd=tmp_path)
    assert r.returncode == 2 and "cannot create the output directory" in r.stderr
    assert "Traceback" not in r.stderr
