"""Hostile and extreme input files (issue 13): every shipped file in problems/ is mutated the way
a script generating thousands of files would, and the contract is asserted:

* invalid input -> one SpecError, short (< 300 characters), naming the file and a YAML key that
  exists in the mutated document (the key the user wrote, not an internal field), no Python
  warning, no other exception;
* valid input -> a loaded object.

The bounded reader (size, depth, aliases) and the CLI (exit 2, nothing written) are checked on
fixed hostile files; a handful of valid-but-extreme problems are solved on tiny grids and must
end in a solver outcome (SolverFailed / VerificationFailed / NonFiniteError or success), never
another exception.
"""
from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from attopt.errors import AttoptError, NonFiniteError, SolverFailed, SpecError, VerificationFailed
from attopt.problem.loader import _lookup, _parts, problem_from_dict
from attopt.problem.yaml_io import MAX_DEPTH, parse_yaml, read_yaml
from attopt.scenario.loader import any_scenario_from_dict, scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / "problems").glob("**/*.yaml"))
MAX_MESSAGE = 300


def _campaign(data, source):
    from attopt.campaign.spec import campaign_from_dict
    return campaign_from_dict(data, source, base_dir=ROOT / "problems")


def _nmpc(data, source):
    from attopt.mpc.nmpc.schema import spec_from_dict
    return spec_from_dict(data, source)


# dict loaders of the kinds attopt check knows (attopt.cli.check.FILE_KINDS)
LOADERS = {"problem": problem_from_dict, "scenario": any_scenario_from_dict,
           "campaign": _campaign, "nmpc": _nmpc}


def _kind(doc):
    from attopt.cli.check import detect_kind
    try:
        return detect_kind(doc, "<doc>").name
    except SpecError:
        return None


def _yaml_keys():
    """Every key of every attopt file model (the names a user can write)."""
    from pydantic import BaseModel
    import attopt.campaign.spec  # noqa: F401 - load the file models
    import attopt.mpc.nmpc.schema  # noqa: F401
    import attopt.problem.schema  # noqa: F401
    import attopt.scenario.schema  # noqa: F401
    keys, todo = set(), [BaseModel]
    while todo:
        cls = todo.pop()
        todo.extend(cls.__subclasses__())
        if cls.__module__.startswith("attopt."):
            keys |= set(cls.model_fields)
    return keys


YAML_KEYS = _yaml_keys()
DOCS = [(f, yaml.safe_load(f.read_text())) for f in FILES]
KNOWN = [(f, d) for f, d in DOCS if _kind(d) in LOADERS]
MINE = ("problem", "scenario", "nmpc", "campaign")   # every kind meets the contract


def _params():
    """KNOWN as pytest params (every kind is held to the contract: no xfail)."""
    assert {_kind(d) for _, d in KNOWN} <= set(MINE), "a file kind outside the contract"
    return [pytest.param(f, d, id=f.name) for f, d in KNOWN]


def test_every_shipped_file_is_covered():
    # a new file kind registered with attopt check must be given a dict loader here
    from attopt.cli.check import FILE_KINDS
    assert KNOWN, "no shipped file found"
    assert {k.name for k in FILE_KINDS} <= set(LOADERS), "a file kind without a loader here"
    assert [f.name for f, d in DOCS if _kind(d) not in LOADERS] == []


def _paths(doc, prefix=()):
    """Every path (tuple of keys / indices) in a parsed document."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.append(prefix + (i,))
            out += _paths(v, prefix + (i,))
    return out


def _numeric_leaves():
    """``(file, kind, document, path)`` for every numeric leaf (not a bool) of every shipped
    file this module loads."""
    for path, doc in [(f, d) for f, d in KNOWN if _kind(d) in MINE]:
        kind = _kind(doc)
        for where in _paths(doc):
            v = _lookup(doc, list(where))
            if not isinstance(v, bool) and isinstance(v, (int, float)):
                yield path, kind, doc, where


def _set(doc, path, value):
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def _delete(doc, path):
    node = doc
    for p in path[:-1]:
        node = node[p]
    del node[path[-1]]


HOSTILE = st.sampled_from([
    math.nan, math.inf, -math.inf, 1e308, -1e308, 1e300, 1e20, 1e13, 1e-300, -1e-300, 0, 0.0,
    -1, -1.0, 10 ** 400, 2 ** 64, True, "", "x" * 5000, "1.0", None, [], {}, [1.0],
    [1.0, 2.0], [1e308, 0, 0], [math.nan, 0, 0], [0, 0, 0], [-1e308, 1, 1], [1, 1e308, 1],
    [[1.0, 2.0, 3.0]] * 3, [[[[[[[1.0]]]]]]], {"x": 1}, {"x": "y" * 5000}, [-1.0] * 500,
    [[1.0, 0.0, 0.0]] * 300,
])


_MISSING = object()


def _get(doc, parts):
    """The value at a field path, or _MISSING; a mapping key may itself contain dots
    (campaign dispersions: ``spacecraft.inertia_kg_m2``)."""
    parts = list(parts)
    while parts:
        p = parts.pop(0)
        if isinstance(p, int):
            if not (isinstance(doc, list) and -len(doc) <= p < len(doc)):
                return _MISSING
            doc = doc[p]
            continue
        if not isinstance(doc, dict):
            return _MISSING
        key = p
        while key not in doc and parts:   # a dotted key (campaign dispersion paths)
            nxt = parts.pop(0)
            key = f"{key}[{nxt}]" if isinstance(nxt, int) else f"{key}.{nxt}"
        if key not in doc:
            return _MISSING
        doc = doc[key]
    return doc


def _check_refusal(err: SpecError, source: str, doc):
    text = str(err)
    # the budget is for what attopt says, not for the path of the user's file (CI clones the
    # repository into a folder of any length)
    said = text.replace(source, "<file>")
    assert len(said) < MAX_MESSAGE, f"message too long ({len(said)}): {text[:400]}"
    assert "Traceback" not in text
    assert source in text
    if err.field and err.field != "<top level>":
        parts = _parts(err.field)
        # the named field exists in what the user wrote, or is a key they must add (missing)
        # to an existing mapping
        found = _get(doc, parts) is not _MISSING or (
            isinstance(parts[-1], str) and parts[-1] in YAML_KEYS
            and isinstance(_get(doc, parts[:-1]), dict))
        assert found, f"field {err.field!r} is not a key of the document: {text}"


def _load(kind, doc, source):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            return LOADERS[kind](doc, source)
        except SpecError as err:
            _check_refusal(err, source, doc)
            return err


_SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                     suppress_health_check=[HealthCheck.too_slow,
                                            HealthCheck.function_scoped_fixture])


@pytest.mark.parametrize("path,doc", _params())
@_SETTINGS
@given(data=st.data())
def test_value_mutations_keep_the_contract(path, doc, data):
    kind = _kind(doc)
    paths = _paths(doc)
    where = data.draw(st.sampled_from(paths))
    value = data.draw(HOSTILE)
    mutated = copy.deepcopy(doc)
    _set(mutated, where, copy.deepcopy(value))
    _load(kind, mutated, str(path))


@pytest.mark.parametrize("path,doc", _params())
@_SETTINGS
@given(data=st.data())
def test_structural_mutations_keep_the_contract(path, doc, data):
    kind = _kind(doc)
    mutated = copy.deepcopy(doc)
    op = data.draw(st.sampled_from(["delete", "unknown", "rename"]))
    maps = [p for p in _paths(doc) if isinstance(_lookup(doc, list(p)), dict)] + [()]
    where = data.draw(st.sampled_from(maps))
    node = _lookup(mutated, list(where)) if where else mutated
    if op == "unknown" or not node:
        node[data.draw(st.sampled_from(["angle", "rate", "sigma", "inertia", "zzz", "type_"]))] = 1
    else:
        key = data.draw(st.sampled_from(sorted(node, key=str)))
        value = node.pop(key)
        if op == "rename":
            node[str(key)[:-1] or "k"] = value
    result = _load(kind, mutated, str(path))
    if op == "unknown":
        assert isinstance(result, SpecError)


def test_every_numeric_leaf_refuses_nan_inf_and_huge():
    """One rule for every number: NaN, Inf and 1e308 anywhere are refused, blamed on the key."""
    for path, kind, doc, where in _numeric_leaves():
        for bad in (math.nan, math.inf, 1e308):
            mutated = copy.deepcopy(doc)
            _set(mutated, where, bad)
            err = _load(kind, mutated, str(path))
            assert isinstance(err, SpecError), (path.name, where, bad)
            key = next(p for p in reversed(where) if isinstance(p, str))
            assert key in str(err), (path.name, where, str(err))


# ----------------------------------------------------------------------------- reader bounds

def _bomb(levels=9):
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    lines.append(f"name: *a{levels - 1}")
    return "\n".join(lines) + "\n"


_HOSTILE_TEXTS = [
    (_bomb(), "alias"),
    ("x: " + "[" * 100_000 + "]" * 100_000, "nesting"),
    ("x: " + "{a: " * 100_000 + "1" + "}" * 100_000, "nesting"),
    ("x:\n" + "".join(" " * (i + 1) + "- \n" for i in range(MAX_DEPTH + 5)), "nesting"),
    ("x: " + "9" * 10_000, "digits"),
    ("x: !!python/object/apply:os.system ['true']", "invalid YAML"),
    ("a: 1\na: 2\n", "duplicate"),
]


@pytest.mark.parametrize("text,needle", _HOSTILE_TEXTS,
                         ids=["bomb", "deep-list", "deep-map", "deep-block", "long-int",
                              "python-tag", "duplicate"])
def test_reader_refuses_resource_exhaustion(text, needle):
    with pytest.raises(SpecError) as ei:
        parse_yaml(text, "hostile.yaml")
    assert needle in str(ei.value) and len(str(ei.value)) < MAX_MESSAGE


def test_reader_accepts_small_aliases():
    assert parse_yaml("v: &v [1, 0, 0]\nw: *v\n") == {"v": [1, 0, 0], "w": [1, 0, 0]}


def test_reader_refuses_large_files_before_reading(tmp_path):
    big = tmp_path / "big.yaml"
    with open(big, "wb") as fh:  # sparse: 50 MB without writing them
        fh.truncate(50 * 1024 * 1024)
    with pytest.raises(SpecError, match="byte limit"):
        read_yaml(big)
    small = tmp_path / "small.yaml"
    small.write_text("name: x\n" + "#" * 2000 + "\n")
    with pytest.raises(SpecError, match="byte limit"):
        read_yaml(small, max_bytes=1000)
    assert read_yaml(small) == {"name": "x"}


def test_reader_limit_overridable_by_environment(tmp_path, monkeypatch):
    f = tmp_path / "f.yaml"
    f.write_text("name: x\n" + "#" * 2000 + "\n")
    monkeypatch.setenv("ATTOPT_MAX_YAML_BYTES", "100")
    with pytest.raises(SpecError, match="100-byte limit"):
        read_yaml(f)


# ----------------------------------------------------------------------------- the issue's cases

B1A = ROOT / "problems" / "b1a_symmetric_180.yaml"
KEEP_OUT = ROOT / "problems" / "keep_out_sun.yaml"
EST = sorted((ROOT / "problems").glob("estimation_*.yaml"))


@pytest.mark.parametrize("where,value,key", [
    (("spacecraft", "inertia_kg_m2"), [1.0e308, 1, 1], "spacecraft.inertia_kg_m2"),
    (("spacecraft", "inertia_kg_m2"), [-1.0e308, 1, 1], "spacecraft.inertia_kg_m2"),
    (("spacecraft", "inertia_kg_m2"), [1, 1.0e308, 1], "spacecraft.inertia_kg_m2"),
    (("final", "attitude", "angle_deg"), math.nan, "final.attitude.angle_deg"),
    (("actuators", 0, "max_torque_Nm"), 1e20, "actuators[0].max_torque_Nm"),
    (("objective", "max_final_time_s"), 1e-300, "objective.max_final_time_s"),
    (("objective", "max_final_time_s"), 1e-4, "objective.max_final_time_s"),
])
def test_issue_cases_problem(where, value, key):
    doc = yaml.safe_load(B1A.read_text())
    _set(doc, where, value)
    with pytest.raises(SpecError) as ei:
        problem_from_dict(doc, str(B1A))
    assert ei.value.field == key, str(ei.value)


def test_issue_case_min_energy_final_time():
    doc = yaml.safe_load((ROOT / "problems" / "min_energy_smallsat.yaml").read_text())
    for t in (1e300, 1e-300, 1e-4):
        doc["objective"]["final_time_s"] = t
        with pytest.raises(SpecError) as ei:
            problem_from_dict(doc, "f.yaml")
        assert ei.value.field == "objective.final_time_s"


def test_issue_case_huge_direction_is_refused_and_tiny_one_normalised():
    doc = yaml.safe_load(KEEP_OUT.read_text())
    doc["constraints"]["keep_out"][0]["boresight_B"] = [1e308, 0, 0]
    with pytest.raises(SpecError) as ei:
        problem_from_dict(doc, "f.yaml")
    assert ei.value.field == "constraints.keep_out[0].boresight_B"
    # the API scales before normalising: a huge or tiny direction is still a unit vector
    from attopt.problem.spec import Cone, ConeKind
    for v in ([1e308, 0, 0], [1e-200, 1e-200, 0]):
        c = Cone("c", ConeKind.KEEP_OUT, v, [0, 0, 1], 0.3)
        assert abs(float(c.boresight_B @ c.boresight_B) - 1) < 1e-15


def test_orbit_errors_name_the_yaml_key():
    doc = yaml.safe_load((ROOT / "problems" / "magnetorquer_slow_slew.yaml").read_text())
    orbit = doc["environment"]["orbit"]
    orbit.pop("altitude_km", None)
    orbit["semi_major_axis_km"] = 7000.0
    orbit["eccentricity"] = 1.5
    with pytest.raises(SpecError) as ei:
        problem_from_dict(doc, "f.yaml")
    assert ei.value.field == "environment.orbit.eccentricity", str(ei.value)
    orbit["eccentricity"] = 0.5
    with pytest.raises(SpecError) as ei:
        problem_from_dict(doc, "f.yaml")
    assert ei.value.field == "environment.orbit.semi_major_axis_km", str(ei.value)


def test_cone_and_rate_errors_name_the_yaml_key():
    doc = yaml.safe_load(KEEP_OUT.read_text())
    doc["constraints"]["keep_out"][0].pop("half_angle_rad", None)
    doc["constraints"]["keep_out"][0]["half_angle_deg"] = 190.0
    with pytest.raises(SpecError) as ei:
        problem_from_dict(doc, "f.yaml")
    assert ei.value.field == "constraints.keep_out[0].half_angle_deg", str(ei.value)
    doc = yaml.safe_load((ROOT / "problems" / "rate_limited.yaml").read_text())
    c = doc["constraints"]
    for k in [k for k in c if k.startswith("max_rate")]:
        del c[k]
    c["max_rate_deg_s"] = [1.0, -1.0, 1.0]
    with pytest.raises(SpecError) as ei:
        problem_from_dict(doc, "f.yaml")
    assert ei.value.field == "constraints.max_rate_deg_s", str(ei.value)


@pytest.mark.parametrize("where,value", [
    (("duration_s",), math.inf), (("duration_s",), 1e308),
    (("sensors", "gyro", "rate_hz"), 1e308),
])
def test_issue_cases_scenario(where, value):
    doc = yaml.safe_load(EST[0].read_text())
    _set(doc, where, value)
    with pytest.raises(SpecError) as ei:
        scenario_from_dict(doc, str(EST[0]))
    assert ei.value.field == ".".join(where), str(ei.value)


def test_issue_case_nan_body_rate():
    doc = next(d for f, d in KNOWN if _kind(d) == "scenario"
               and d["attitude"].get("profile") == "constant_rate")
    doc = copy.deepcopy(doc)
    doc["attitude"]["rate_deg_s"] = [math.nan, 0.0, 0.0]
    with pytest.raises(SpecError) as ei:
        scenario_from_dict(doc, "s.yaml")
    assert ei.value.field == "attitude.rate_deg_s"


# ----------------------------------------------------------------------------- valid, unsolvable

@pytest.mark.slow
@pytest.mark.parametrize("mutate", [
    lambda d: (d["actuators"][0].__setitem__("max_torque_Nm", [1e9] * 3),
               d["spacecraft"].__setitem__("inertia_kg_m2", [1e-12] * 3)),
    lambda d: (d["actuators"][0].__setitem__("max_torque_Nm", [1e-12] * 3),
               d["spacecraft"].__setitem__("inertia_kg_m2", [1e9] * 3)),
    lambda d: d["objective"].__setitem__("max_final_time_s", 1e-3),
    lambda d: d["final"].__setitem__("rate_rad_s", [1e3, 0, 0]),          # the largest rate
    lambda d: d["initial"].__setitem__("rate_rad_s", [0, -1e3, 0]),
    lambda d: d.__setitem__("objective", {"type": "minimum_energy", "final_time_s": 1e9}),
])
def test_valid_extreme_problems_end_in_a_solver_outcome(mutate):
    from attopt.mpc.slew import solve
    doc = yaml.safe_load(B1A.read_text())
    doc["solver"] = {"intervals": 8, "multistart": 1, "refine": False, "max_iterations": 100}
    mutate(doc)
    problem = problem_from_dict(doc, "x.yaml")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            solve(problem)
        except (SolverFailed, VerificationFailed, NonFiniteError):
            pass


# ----------------------------------------------------------------------------- through the CLI

def _cli(args, cwd):
    env = dict(os.environ, PYTHONWARNINGS="default")
    return subprocess.run([sys.executable, "-m", "attopt", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("text", [
    _bomb(),
    "name: x\nspacecraft: {inertia_kg_m2: " + "[" * 50_000 + "]" * 50_000 + "}\n",
    B1A.read_text().replace("[[1, 0, 0], [0, 1, 0], [0, 0, 1]]", "[1.0e+308, 1, 1]"),
    B1A.read_text().replace("angle_deg: 180", "angle_deg: .nan"),
], ids=["bomb", "deep", "huge-inertia", "nan-angle"])
@pytest.mark.parametrize("command", ["check", pytest.param("solve", marks=pytest.mark.slow)])
def test_cli_exit_2_short_message_nothing_written(tmp_path, text, command):
    f = tmp_path / "in.yaml"
    f.write_text(text)
    before = sorted(p.name for p in tmp_path.iterdir())
    r = _cli([command, str(f)], tmp_path)
    assert r.returncode == 2, r.stderr[-500:]
    assert "Traceback" not in r.stderr and "Warning" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and len(lines[0].replace(str(f), "<file>")) < MAX_MESSAGE, \
        r.stderr[:500]
    assert str(f) in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.slow
def test_cli_estimate_refuses_hostile_scenario(tmp_path):
    doc = yaml.safe_load(EST[0].read_text())
    doc["duration_s"] = math.inf
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(doc))
    r = _cli(["estimate", str(f)], tmp_path)
    assert r.returncode == 2, r.stderr[-500:]
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "duration_s" in lines[0]
    assert len(lines[0].replace(str(f), "<file>")) < MAX_MESSAGE
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]


def test_attopt_error_family():
    assert issubclass(SpecError, AttoptError)


@pytest.mark.slow
def test_every_leaf_error_names_a_key_the_user_wrote():
    """The spec-field -> YAML-key mapping, over every field: each numeric leaf (and each list
    element) of every shipped file set to a domain-violating value; any refusal must name a
    key of the document or a schema key under an existing mapping, never an internal name
    (``i_rad``, ``half_angle``, ``max_rate.max_rate``)."""
    refused = 0
    for path, kind, doc, where in _numeric_leaves():
        for bad in (-1.0, 400.0):
            mutated = copy.deepcopy(doc)
            _set(mutated, where, bad)
            out = _load(kind, mutated, str(path))   # asserts the naming contract
            refused += isinstance(out, SpecError)
    assert refused > 50   # the sweep is not vacuous


def test_rate_limit_that_cannot_reach_the_target_is_refused_before_solving():
    """180 deg at |omega| <= w needs t_f >= pi / w: refused when max_final_time_s is shorter,
    accepted just above (a necessary condition, so never a false refusal)."""
    from attopt.errors import InfeasibleError
    doc = yaml.safe_load(B1A.read_text())
    w = np.pi / 10
    doc["constraints"] = {"max_rate_norm_rad_s": w}
    doc["objective"]["max_final_time_s"] = 9.99
    with pytest.raises(InfeasibleError) as ei:
        problem_from_dict(doc, "f.yaml")
    assert ei.value.field == "constraints.max_rate_norm_rad_s"
    doc["objective"]["max_final_time_s"] = 10.01
    problem_from_dict(doc, "f.yaml")
    doc["objective"].pop("max_final_time_s")
    doc["constraints"] = {"max_rate_rad_s": 1e-12}          # pi / (sqrt(3) 1e-12) > 1e9 s
    with pytest.raises(InfeasibleError):
        problem_from_dict(doc, "f.yaml")
