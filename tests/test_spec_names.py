"""Spec fields carry the YAML keys' names (issue 12, item 7); the former Python names still work
for a deprecation period, with a DeprecationWarning, through the one mechanism
(:func:`attopt._deprecation.renamed_fields`)."""
import copy
import dataclasses
import inspect
import pickle
import warnings

import numpy as np
import pytest

from attopt.actuators.cmg import CMGArraySpec
from attopt.actuators.thrusters import ThrusterArraySpec
from attopt.actuators.wheels import WheelArraySpec
from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.errors import SpecError
from attopt.problem.loader import problem_from_dict

_C12 = ThrusterArraySpec.couples12(0.5, 1.0)
_P4 = CMGArraySpec.pyramid4(rotor_momentum_Nms=5.0, max_gimbal_rate_rad_s=0.5)
_D0 = np.deg2rad([10.0, -20.0, 30.0, 5.0])

# (class, the other keyword arguments, {new name: value}, {new: old}, a different value per new)
CASES = [
    (RigidBodySpec, {}, {"inertia_kg_m2": np.diag([5621.0, 4547.0, 2364.0])},
     {"inertia_kg_m2": "inertia_B"}, {"inertia_kg_m2": np.diag([5621.0, 4547.0, 2365.0])}),
    (ThrusterArraySpec, {"directions_B": _C12.directions_B, "max_thrust_N": 1.0},
     {"positions_m": _C12.positions_m, "com_m": [0.01, -0.02, 0.03]},
     {"positions_m": "positions_B", "com_m": "com_B"},
     {"positions_m": 1.1 * _C12.positions_m, "com_m": [0.01, -0.02, 0.04]}),
    (CMGArraySpec, {"gimbal_axes_B": _P4.gimbal_axes_B, "spin_axes_B": _P4.spin_axes_B,
                    "rotor_momentum_Nms": 5.0, "max_gimbal_rate_rad_s": 0.5},
     {"gimbal_angles_rad": _D0}, {"gimbal_angles_rad": "initial_gimbal_rad"},
     {"gimbal_angles_rad": _D0 + 0.01}),
    (WheelArraySpec, {"axes_B": np.eye(3), "max_torque_Nm": 0.1, "max_momentum_Nms": 1.0},
     {"spin_inertia_kg_m2": [0.01, 0.02, 0.03]}, {"spin_inertia_kg_m2": "spin_inertia_kgm2"},
     {"spin_inertia_kg_m2": [0.01, 0.02, 0.04]}),
]
IDS = [c[0].__name__ for c in CASES]


def _quiet(fn, *a, **kw):
    """``fn(*a, **kw)`` with every warning an error: the new names raise none."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return fn(*a, **kw)


@pytest.mark.parametrize("cls, other, new, names, different", CASES, ids=IDS)
def test_new_names_work_silently_and_hold_the_values(cls, other, new, names, different):
    spec = _quiet(cls, **other, **new)
    for name, value in new.items():
        got = _quiet(getattr, spec, name)
        assert np.allclose(got, value), name
    params = inspect.signature(cls).parameters
    assert set(new) <= set(params) and not set(names.values()) & set(params)
    # the equality used below can fail: a different value gives a different spec
    assert _quiet(cls, **other, **{**new, **different}) != spec
    assert _quiet(dataclasses.replace, spec, **different) == _quiet(cls, **other, **{**new,
                                                                                  **different})


@pytest.mark.parametrize("cls, other, new, names, different", CASES, ids=IDS)
def test_old_names_warn_and_give_equal_specs(cls, other, new, names, different):
    spec = _quiet(cls, **other, **new)
    old_kw = {names[k]: v for k, v in new.items()}
    with pytest.warns(DeprecationWarning) as rec:
        old = cls(**other, **old_kw)
    assert old == spec
    messages = " ".join(str(w.message) for w in rec)
    for new_name, old_name in names.items():
        assert f"{old_name}=" in messages and new_name in messages
        assert rec[0].filename == __file__           # points at the caller
        with pytest.warns(DeprecationWarning, match=f"{old_name} is deprecated; use {new_name}"):
            value = getattr(spec, old_name)
        assert value is getattr(spec, new_name)
    with pytest.warns(DeprecationWarning):
        assert cls(**other, **{names[k]: v for k, v in different.items()}) != spec


@pytest.mark.parametrize("cls, other, new, names, different", CASES, ids=IDS)
def test_both_names_is_a_spec_error(cls, other, new, names, different):
    k = next(iter(new))
    with pytest.raises(SpecError) as e:
        cls(**other, **new, **{names[k]: new[k]})
    assert e.value.field == names[k]


@pytest.mark.parametrize("cls, other, new, names, different", CASES, ids=IDS)
def test_renamed_specs_copy_and_pickle(cls, other, new, names, different):
    """Campaigns send specs to worker processes: the renamed classes still round-trip."""
    spec = _quiet(cls, **other, **new)
    assert _quiet(pickle.loads, pickle.dumps(spec)) == spec
    assert _quiet(copy.deepcopy, spec) == spec


def test_positional_order_unchanged():
    """The rename changed names only: positional construction gives the same specs."""
    J = np.diag([1.0, 2.0, 2.5])
    assert _quiet(RigidBodySpec, J) == RigidBodySpec(inertia_kg_m2=J)
    t = _quiet(ThrusterArraySpec, _C12.positions_m, _C12.directions_B, 1.0, 220.0, 0.0,
               [0, 0, 0.1])
    assert np.array_equal(t.com_m, [0, 0, 0.1])
    c = _quiet(CMGArraySpec, _P4.gimbal_axes_B, _P4.spin_axes_B, 5.0, 0.5, _D0)
    assert np.allclose(c.gimbal_angles_rad, _D0)


def _doc(actuator, **initial):
    return {"name": "names", "spacecraft": {"inertia_kg_m2": [[10.0, 0.2, -0.1],
                                                              [0.2, 12.0, 0.15],
                                                              [-0.1, 0.15, 8.0]]},
            "actuators": [actuator],
            "initial": {"attitude": {"quaternion": [0, 0, 0, 1]}, **initial},
            "final": {"attitude": {"axis": [0, 0, 1], "angle_deg": 30}},
            "objective": {"type": "minimum_time"}}


def test_loader_fills_the_fields_of_the_same_names_without_warnings():
    """The YAML value of each key is the spec field of that name, and loading through the
    package raises no DeprecationWarning (every internal use is renamed)."""
    d = np.deg2rad([10.0, -20.0, 30.0, 5.0])
    p = _quiet(problem_from_dict, _doc({"type": "cmg", "preset": "pyramid4",
                                        "rotor_momentum_Nms": 5.0, "max_gimbal_rate_deg_s": 30},
                                       gimbal_angles_rad=d.tolist()))
    assert np.allclose(p.body.inertia_kg_m2, [[10.0, 0.2, -0.1], [0.2, 12.0, 0.15],
                                               [-0.1, 0.15, 8.0]])
    assert np.allclose(p.actuators[0].spec.gimbal_angles_rad, d)
    _quiet(p.plant)
    q = _quiet(problem_from_dict, _doc({"type": "thrusters", "preset": "couples12", "arm_m": 0.5,
                                        "max_thrust_N": 1.0, "com_m": [0.01, 0.0, -0.02]}))
    t = q.actuators[0].spec
    assert np.allclose(t.com_m, [0.01, 0.0, -0.02])
    # the torque arm is measured from com_m: (r_i - c) x f_i for every thruster
    arm = t.positions_m - np.array([0.01, 0.0, -0.02])[:, None]
    assert np.allclose(t.torque_matrix, np.cross(arm.T, t.directions_B.T).T)


def test_loader_names_the_yaml_key_of_a_renamed_field():
    """A bad value of a renamed field is reported at the key the user wrote."""
    with pytest.raises(SpecError) as e:
        problem_from_dict(_doc({"type": "cmg", "preset": "pyramid4", "rotor_momentum_Nms": 5.0,
                                "max_gimbal_rate_deg_s": 30}, gimbal_angles_deg=[90] * 4))
    assert e.value.field == "initial.gimbal_angles_deg"
    with pytest.raises(SpecError) as e:
        problem_from_dict(_doc({"type": "thrusters", "positions_m": [[0, 0, 0]] * 2,
                                "directions_B": [[1, 0, 0], [0, 1, 0]], "max_thrust_N": 1.0}))
    assert e.value.field == "actuators[0].positions_m"


def test_old_names_through_the_presets_warn_at_the_callers_line():
    """A preset passing an old keyword on (``couples12(..., com_B=...)``) still warns, and the
    warning points at the caller's file (so Python's default filters show it)."""
    with pytest.warns(DeprecationWarning, match="com_B") as rec:
        t = ThrusterArraySpec.couples12(0.5, 1.0, com_B=[0, 0, 0.1])
    assert rec[0].filename == __file__
    assert t == _quiet(ThrusterArraySpec.couples12, 0.5, 1.0, com_m=[0, 0, 0.1])
    with pytest.warns(DeprecationWarning, match="initial_gimbal_rad") as rec:
        c = CMGArraySpec.pyramid4(rotor_momentum_Nms=5.0, max_gimbal_rate_rad_s=0.5,
                                  initial_gimbal_rad=_D0)
    assert rec[0].filename == __file__ and np.allclose(c.gimbal_angles_rad, _D0)
    with pytest.warns(DeprecationWarning, match="spin_inertia_kgm2") as rec:
        w = WheelArraySpec.pyramid4(spin_inertia_kgm2=0.01, max_torque_Nm=0.1,
                                    max_momentum_Nms=1.0)
    assert rec[0].filename == __file__ and np.allclose(w.spin_inertia_kg_m2, 0.01)
