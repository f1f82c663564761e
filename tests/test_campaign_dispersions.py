"""Campaign dispersions: paths, distributions, physical inertia draws, seeds, one-line errors."""
import copy
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from attopt.campaign import campaign_from_dict
from attopt.campaign import schema as S
from attopt.campaign.dispersions import Dispersion, draw_inertia, stream_key
from attopt.campaign.paths import get_path, parse_path, set_path
from attopt.campaign.spec import NOISE_STREAM, run_seed_sequence
from attopt.dynamics.quaternion import quat_angle, quat_error, quat_to_dcm
from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.errors import SpecError
from attopt.problem.yaml_io import read_yaml
from attopt.sensors.base import small_rotation_quat

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "problems" / "campaign_single_axis_nominal.yaml"


def _camp(dispersions, nominal=None, **kw):
    data = {"name": "t", "nominal": "nominal.yaml", "kind": kw.pop("kind", "slew"), "seed": 11,
            "dispersions": dispersions, **kw}
    return campaign_from_dict(data, "c.yaml",
                              nominal_document=nominal or read_yaml(NOMINAL))


# ---- paths ----------------------------------------------------------------------------------

def test_paths_parse_get_set():
    doc = {"a": {"b": [1.0, {"c": [[1, 2], [3, 4]]}]}}
    parts = parse_path("a.b[1].c[1][0]")
    assert parts == ("a", "b", 1, "c", 1, 0)
    assert get_path(doc, parts) == 3
    new = set_path(doc, parts, 9.5)
    assert get_path(new, parts) == 9.5 and get_path(doc, parts) == 3   # input untouched


@pytest.mark.parametrize("path, match", [
    ("a..b", "empty key"), ("a.", "ends with"), ("[0].a", "start with a key"),
    ("a b", "malformed"), ("a.b[x]", "malformed")])
def test_malformed_paths(path, match):
    with pytest.raises(SpecError, match=match):
        parse_path(path)


def test_missing_field_names_it_and_suggests():
    with pytest.raises(SpecError) as e:
        _camp({"spacecraft.inertia_kgm2": {"type": "inertia", "axes_rms_deg": 1}})
    assert e.value.field == "dispersions.spacecraft.inertia_kgm2"
    assert "did you mean 'inertia_kg_m2'" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(SpecError, match=r"index \[3\] is out of range"):
        _camp({"actuators[0].max_torque_Nm[3]": {"type": "normal", "sigma": 0.1}})


# ---- one-line errors naming the field ----------------------------------------------------------

@pytest.mark.parametrize("spec, field, match", [
    ({"type": "normal", "sigm": 0.1}, "dispersions.actuators[0].max_torque_Nm",
     "did you mean 'sigma'"),
    ({"type": "gauss", "sigma": 0.1}, "dispersions.actuators[0].max_torque_Nm",
     "unknown distribution type 'gauss'"),
    ({"type": "normal", "sigma": [0.1, 0.2]}, "dispersions.actuators[0].max_torque_Nm.sigma",
     "shape"),
    ({"type": "normal", "sigma": -0.1}, "dispersions.actuators[0].max_torque_Nm.sigma",
     "negative"),
    ({"type": "uniform", "low": 0.1}, "dispersions.actuators[0].max_torque_Nm",
     "both low and high"),
    ({"type": "uniform", "low": [0, 0, 1], "high": [1, 1, 0.5]},
     "dispersions.actuators[0].max_torque_Nm.high", "below low"),
    ({"type": "truncated_normal", "sigma": 0.1}, "dispersions.actuators[0].max_torque_Nm",
     "truncate_sigmas"),
    ({"type": "normal", "sigma": float("nan")}, "dispersions.actuators[0].max_torque_Nm",
     "finite"),
    ({"type": "random_rotation", "rms": 1}, "dispersions.actuators[0].max_torque_Nm",
     "'rms' has no unit; write one of 'rms_deg', 'rms_rad'"),
    ({"type": "failure", "probability": 1.5, "set_to": 0},
     "dispersions.actuators[0].max_torque_Nm.probability", "less than or equal to 1"),
    ({"type": "uniform_integer", "low": 1, "high": 3}, "dispersions.actuators[0].max_torque_Nm",
     "whole-number"),
])
def test_bad_dispersion_is_one_line_spec_error(spec, field, match):
    with pytest.raises(SpecError, match=match) as e:
        _camp({"actuators[0].max_torque_Nm": spec})
    assert e.value.field == field
    assert "\n" not in str(e.value) and str(e.value).startswith("c.yaml: field ")


def test_raw_inertia_entries_are_refused():
    with pytest.raises(SpecError, match="type: inertia") as e:
        _camp({"spacecraft.inertia_kg_m2[2]": {"type": "normal", "sigma": 0.1}})
    assert e.value.field == "dispersions.spacecraft.inertia_kg_m2[2]"


def test_integer_field_needs_uniform_integer():
    with pytest.raises(SpecError, match="uniform_integer"):
        _camp({"solver.intervals": {"type": "normal", "sigma": 2.0}})
    c = _camp({"solver.intervals": {"type": "uniform_integer", "low": 10, "high": 12}})
    vals = {c.draw(i).document["solver"]["intervals"] for i in range(40)}
    assert vals == {10, 11, 12}


def test_bad_override_and_invalid_nominal():
    with pytest.raises(SpecError) as e:
        _camp({}, overrides={"solver.intervalz": 10})
    assert e.value.field == "overrides.solver.intervalz"
    with pytest.raises(SpecError, match="nominal file .after overrides. is invalid") as e:
        _camp({}, overrides={"solver.intervals": -3})
    assert e.value.field == "nominal"


# ---- seeds ------------------------------------------------------------------------------------

def test_run_seed_is_the_spawned_child():
    children = np.random.SeedSequence(11).spawn(20)
    for i in (0, 7, 19):
        a = run_seed_sequence(11, i)
        assert a.spawn_key == children[i].spawn_key == (i,)
        np.testing.assert_array_equal(a.generate_state(4), children[i].generate_state(4))
    # a dispersion's stream is keyed by its path, apart from the run's noise stream (the drawn
    # values of that stream are checked against a hand-made generator below)
    k = stream_key("actuators[0].max_torque_Nm")
    assert k != NOISE_STREAM


def test_draw_depends_on_seed_and_index_only():
    d = {"actuators[0].max_torque_Nm[2]": {"type": "normal", "sigma_fraction": 0.05},
         "final.attitude": {"type": "random_rotation", "rms_deg": 2.0}}
    c = _camp(d)
    forward = [c.draw(i).params for i in range(6)]
    backward = [c.draw(i).params for i in reversed(range(6))][::-1]
    assert forward == backward
    # by hand: the dispersion's stream
    rng = np.random.default_rng(np.random.SeedSequence(
        11, spawn_key=(4, stream_key("actuators[0].max_torque_Nm[2]"))))
    assert forward[4]["actuators[0].max_torque_Nm[2]"] == 0.5 * (1 + 0.05 * rng.standard_normal())
    # adding a dispersion leaves the others' draws unchanged
    c2 = _camp({**d, "initial.attitude": {"type": "random_rotation", "rms_deg": 1.0}})
    for i in range(6):
        p = c2.draw(i).params
        assert all(p[k] == v for k, v in forward[i].items())
    # another seed: other draws
    c3 = campaign_from_dict({"name": "t", "nominal": "n", "kind": "slew", "seed": 12,
                             "dispersions": d}, "c.yaml", nominal_document=read_yaml(NOMINAL))
    assert c3.draw(4).params != forward[4]


def test_nominal_document_never_modified():
    c = _camp({"spacecraft.inertia_kg_m2": {"type": "inertia", "moments_sigma_fraction": 0.1,
                                            "axes_rms_deg": 3}})
    before = copy.deepcopy(c.nominal)
    c.draw(0)
    c.draw(1)
    assert c.nominal == before


# ---- distributions ---------------------------------------------------------------------------

def _draws(model, nominal, n, seed=3):
    doc = {"x": copy.deepcopy(nominal)}
    d = Dispersion("x", model)
    d.check(doc)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        dd = copy.deepcopy(doc)
        d.apply(dd, rng)
        out.append(dd["x"])
    return np.array(out, dtype=float)


def test_normal_and_uniform_moments():
    n = 4000
    x = _draws(S.NormalModel(type="normal", sigma=[0.1, 2.0]), [1.0, 5.0], n)
    se = x.std(0) / math.sqrt(n)
    assert np.all(np.abs(x.mean(0) - [1.0, 5.0]) < 4 * se)
    assert x.std(0) == pytest.approx([0.1, 2.0], rel=0.06)
    y = _draws(S.UniformModel(type="uniform", low=2.0, high=4.0), 3.0, n)
    assert y.min() >= 2.0 and y.max() <= 4.0
    assert y.std() == pytest.approx(2 / math.sqrt(12), rel=0.05)
    w = _draws(S.UniformModel(type="uniform", half_width_fraction=0.1), 10.0, n)
    assert w.min() >= 9.0 and w.max() <= 11.0


def test_truncated_normal_stays_in_bounds_with_the_truncated_moments():
    from scipy.stats import truncnorm
    n = 4000
    x = _draws(S.TruncatedNormalModel(type="truncated_normal", sigma=1.0, low=-0.5,
                                      truncate_sigmas=2.0), 0.0, n)
    assert x.min() >= -0.5 and x.max() <= 2.0
    ref = truncnorm(-0.5, 2.0)
    assert abs(x.mean() - ref.mean()) < 4 * ref.std() / math.sqrt(n)
    assert x.std() == pytest.approx(ref.std(), rel=0.06)


def test_random_rotation_rms_angle_and_norm():
    n = 3000
    q = _draws(S.RandomRotationModel(type="random_rotation", rms_deg=2.0),
               [0.0, 0.0, 0.0, 1.0], n)
    ang = np.degrees(quat_angle(q))
    assert np.sqrt(np.mean(ang ** 2)) == pytest.approx(2.0, rel=0.05)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-14)
    # attitude maps: axis-angle becomes a quaternion, error about the nominal of the same RMS
    doc = {"a": {"axis": [0, 0, 1], "angle_deg": 90}}
    d = Dispersion("a", S.RandomRotationModel(type="random_rotation", rms_deg=1.0))
    d.check(doc)
    rng = np.random.default_rng(0)
    errs = []
    q0 = np.array([0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)])
    for _ in range(2000):
        dd = copy.deepcopy(doc)
        p = d.apply(dd, rng)
        e = math.degrees(float(quat_angle(quat_error(q0, np.array(dd["a"]["quaternion"])))))
        assert e == pytest.approx(p[".angle_deg"], abs=1e-9)
        errs.append(e)
    assert np.sqrt(np.mean(np.square(errs))) == pytest.approx(1.0, rel=0.06)
    # each direction of a list is misaligned on its own, norms kept
    v = _draws(S.RandomRotationModel(type="random_rotation", rms_deg=5.0),
               [[1.0, 0, 0], [0, 2.0, 0]], 500)
    assert np.allclose(np.linalg.norm(v, axis=2), [1.0, 2.0])
    a0 = np.degrees(np.arccos(np.clip(v[:, 0, 0], -1, 1)))
    a1 = np.degrees(np.arccos(np.clip(v[:, 1, 1] / 2, -1, 1)))
    assert not np.allclose(a0, a1)


def test_failure_items_and_onset():
    doc = {"failed": [], "t": {"onset_s": 0.0}}
    m = S.FailureModel(type="failure", probability=0.25, items=[0], onset_low_s=10.0,
                       onset_high_s=20.0, onset_field="t.onset_s")
    d = Dispersion("failed", m)
    d.check(doc)
    rng = np.random.default_rng(5)
    hits, onsets = 0, []
    for _ in range(2000):
        dd = copy.deepcopy(doc)
        p = d.apply(dd, rng)
        if dd["failed"] == [0]:
            hits += 1
            assert 10.0 <= dd["t"]["onset_s"] <= 20.0 and p[".onset_s"] == dd["t"]["onset_s"]
            onsets.append(dd["t"]["onset_s"])
        else:
            assert dd["failed"] == [] and dd["t"]["onset_s"] == 0.0 and math.isnan(p[".onset_s"])
    assert abs(hits / 2000 - 0.25) < 4 * math.sqrt(0.25 * 0.75 / 2000)
    assert np.mean(onsets) == pytest.approx(15.0, abs=0.5)


# ---- physical inertia ----------------------------------------------------------------------

@settings(max_examples=60, deadline=None)
@given(moments=st.tuples(*[st.floats(0.5, 50.0)] * 3),
       frac=st.one_of(st.just(0.0), st.floats(1e-6, 0.8)),
       axes=st.one_of(st.just(0.0), st.floats(1e-6, 90.0)), seed=st.integers(0, 2 ** 32 - 1),
       uniform=st.booleans(), tilt=st.tuples(*[st.floats(-3.0, 3.0)] * 3))
def test_dispersed_inertia_is_always_physical(moments, frac, axes, seed, uniform, tilt):
    m = np.sort(moments)
    if m[0] + m[1] < m[2]:             # make the nominal physical
        m[2] = m[0] + m[1]
    R = quat_to_dcm(small_rotation_quat(np.array(tilt)))     # a nominal with products
    J0 = R @ np.diag(m) @ R.T
    J0 = 0.5 * (J0 + J0.T)
    key = "moments_half_width_fraction" if uniform else "moments_sigma_fraction"
    model = S.InertiaModel(type="inertia", **{key: frac}, axes_rms_deg=axes)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        J, mom, phi = draw_inertia(J0, model, rng)
        assert np.array_equal(J, J.T)
        ev = np.linalg.eigvalsh(J)
        assert ev[0] > 0
        assert ev[0] + ev[1] >= ev[2] * (1 - 1e-9)       # RigidBodySpec's tolerance
        np.testing.assert_allclose(np.sort(ev), np.sort(mom), rtol=1e-12, atol=1e-12)
        RigidBodySpec(J)                    # the project's own validation accepts it


def test_inertia_axes_rotation_keeps_moments_and_moves_axes():
    model = S.InertiaModel(type="inertia", axes_rms_deg=3.0)
    J0 = np.diag([10.0, 12.0, 8.0])
    rng = np.random.default_rng(1)
    J, mom, phi = draw_inertia(J0, model, rng)
    np.testing.assert_allclose(mom, [10.0, 12.0, 8.0])
    np.testing.assert_allclose(np.linalg.eigvalsh(J), [8.0, 10.0, 12.0], rtol=1e-13)
    assert np.max(np.abs(J - np.diag(np.diag(J)))) > 1e-3        # products of inertia appear
    # moment k is the one about the principal axis closest to body axis k (non-diagonal J0)
    J1, mom1, _ = draw_inertia(J, S.InertiaModel(type="inertia",
                                                 moments_sigma_kg_m2=[0.0, 0.0, 0.0]), rng)
    np.testing.assert_allclose(mom1, [10.0, 12.0, 8.0], rtol=1e-12)
    np.testing.assert_allclose(J1, J, atol=1e-12)


def test_too_wide_inertia_dispersion_fails_the_draw():
    model = S.InertiaModel(type="inertia", moments_sigma_kg_m2=[0.0, 0.0, 1e6])
    with pytest.raises(SpecError, match="no physical inertia"):
        # J3 must stay within (0, J1 + J2 = 2]: never with sigma 1e6 about 1
        draw_inertia(np.diag([1.0, 1.0, 1.0]), model, np.random.default_rng(0))


CAMPAIGN_FILES = [p for p in sorted((ROOT / "problems").glob("*.yaml"))
                  if "nominal" in read_yaml(p)]     # campaign_single_axis_nominal is a problem


def test_every_campaign_file_is_found():
    assert len(CAMPAIGN_FILES) >= 3


@pytest.mark.parametrize("path", CAMPAIGN_FILES, ids=lambda p: p.stem)
def test_shipped_campaign_files_load_and_draw(path):
    from attopt.campaign import load_campaign
    c = load_campaign(path)
    d = c.draw(3)
    assert d.spawn_key == (3,) and d.params
    assert c.fingerprint == load_campaign(path).fingerprint


def test_whole_number_written_for_a_real_field_can_be_dispersed():
    nominal = read_yaml(NOMINAL)
    nominal["actuators"][0]["max_torque_Nm"] = [1, 1, 1]      # ints in YAML, a float field
    c = _camp({"actuators[0].max_torque_Nm": {"type": "normal", "sigma": 0.01}},
              nominal=nominal)
    assert all(isinstance(v, float) for v in c.draw(0).document["actuators"][0]["max_torque_Nm"])


def test_every_campaign_key_is_documented():
    """docs/campaign-schema.md names every key of every campaign model (and every distribution
    type), so the reference cannot drift from the loader."""
    doc = (ROOT / "docs" / "campaign-schema.md").read_text(encoding="utf-8")
    models = [S.CampaignFile, S.RequirementModel, S.SlewOptionsModel, S.OutputModel,
              *S.DISTRIBUTION_MODELS.values()]
    missing = sorted({(m.__name__, k) for m in models for k in m.model_fields
                      if f"`{k}`" not in doc and f"{k}:" not in doc})
    assert not missing, missing
    assert all(f"`{t}`" in doc for t in S.DISTRIBUTION_MODELS)
