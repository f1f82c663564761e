"""Meta-tests of the public API (in the style of python-control's docstring tests): every
exported name resolves, every public function and class has a docstring, and a public function
taking a physical quantity either names its unit in the parameter or states units in its
docstring; the flat API and the package docstring list every subpackage."""
from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import attopt

ROOT = Path(__file__).resolve().parents[1]

# parameter names that carry their unit (problem-file convention) or a frame tag
_UNIT_SUFFIX = re.compile(r"_(s|ms|rad|deg|m|km|kg|N|Nm|Nms|A|Am2|T|nT|Hz|hz|rad_s|deg_s|deg_h|"
                          r"arcsec|kg_m2|um|mm|J|W|sqrt_s|rad_sqrt_s|rad_s_sqrt_s|m2|m_s|B|N|BN|"
                          r"I|jd|K)$")
# dimensionless by nature
_DIMENSIONLESS = {"n", "k", "tol", "tolerance", "rtol", "atol", "seed", "samples", "steps",
                  "count", "max_iter", "index", "order", "degree", "axis", "alpha", "gain",
                  "confidence", "probability", "percentile", "eps", "fraction", "ratio",
                  "second", "scale", "cap", "weight", "p", "q", "level", "margin"}
# a unit (or the statement that there is none) in a docstring. One-letter units (s, m, N, A,
# T) count only in brackets or after "in" ("(s)", "[N m]", "in s"): as bare words they match
# "A run ...", "the run's" and would pass any docstring.
_UNIT_TEXT = re.compile(r"\b(rad|deg|ms|km|kg|Nm|Nms|nT|uT|Hz|arcsec|SI|dimensionless|unitless|"
                        r"fraction|magnitudes?|seconds?|metres?|radians?|degrees?)\b|\(-\)|"
                        r"rad/s|N m|m/s|A m|\^2|[(\[,] ?(s|m|N|A|T|J|W|K)[)\],]|"
                        r"\bin (s|m|N|A|T)\b")


def _modules():
    mods = []
    for info in pkgutil.walk_packages(attopt.__path__, "attopt."):
        if info.name.endswith("__main__"):
            continue
        mods.append(importlib.import_module(info.name))
    return mods


MODULES = _modules()


def _public(mod):
    for name in getattr(mod, "__all__", ()):
        obj = getattr(mod, name, None)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and \
                getattr(obj, "__module__", None) == mod.__name__:
            yield name, obj


def test_flat_api_resolves_and_is_lazy():
    import subprocess
    import sys
    for name in attopt.__all__:
        assert getattr(attopt, name) is not None, name
    for name in attopt.SUBPACKAGES:
        assert importlib.import_module(f"attopt.{name}")
    code = ("import sys, attopt; heavy = [m for m in ('casadi', 'matplotlib', 'scipy') "
            "if m in sys.modules]; print(heavy)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == "[]", r.stdout       # import attopt stays cheap


def test_readme_flow_names():
    """The issue's flow: attopt.load_problem -> attopt.solve -> sol.save."""
    assert attopt.load_problem.__module__ == "attopt.problem.loader"
    assert attopt.solve.__module__ == "attopt.mpc.slew.solve"
    assert callable(attopt.Solution.save) and callable(attopt.EstimationRun.save)
    assert callable(attopt.SlewProblem.from_yaml) and callable(attopt.Scenario.from_yaml)


def test_every_subpackage_is_listed():
    """Every package and top-level module under attopt/ is in attopt.SUBPACKAGES, in the
    package docstring and in the README's layout section."""
    found = {p.name for p in (ROOT / "attopt").iterdir()
             if p.is_dir() and (p / "__init__.py").exists()}
    listed = set(attopt.SUBPACKAGES)
    assert found <= listed, found - listed
    readme = (ROOT / "README.md").read_text()
    layout = readme.split("## Layout", 1)[1].split("\n## ", 1)[0]
    for name in sorted(found):
        assert re.search(rf"^{name}\b", attopt.__doc__, re.M), name
        assert f"attopt/{name}" in layout, name
    for sub in ("mpc/slew", "mpc/allocation", "mpc/nmpc"):
        if (ROOT / "attopt" / sub).exists():
            assert f"attopt/{sub}" in layout or sub.split("/")[1] in layout, sub


@pytest.mark.parametrize("mod", MODULES, ids=lambda m: m.__name__)
def test_exported_names_resolve(mod):
    missing = [n for n in getattr(mod, "__all__", ()) if not hasattr(mod, n)]
    assert not missing, f"{mod.__name__}.__all__ lists missing names {missing}"


@pytest.mark.parametrize("mod", MODULES, ids=lambda m: m.__name__)
def test_public_docstrings(mod):
    undocumented = [n for n, obj in _public(mod) if not (inspect.getdoc(obj) or "").strip()]
    assert not undocumented, f"{mod.__name__}: no docstring: {undocumented}"


@pytest.mark.parametrize("mod", MODULES, ids=lambda m: m.__name__)
def test_units_stated_where_relevant(mod):
    """A public function with a real-valued parameter whose name carries no unit must state
    units (or that it is dimensionless) in its docstring."""
    bad = []
    for name, obj in _public(mod):
        if not inspect.isfunction(obj):
            continue
        try:
            params = inspect.signature(obj).parameters.values()
        except (TypeError, ValueError):
            continue
        physical = [p.name for p in params
                    if (p.annotation in (float, "float") or isinstance(p.default, float))
                    and not _UNIT_SUFFIX.search(p.name) and p.name not in _DIMENSIONLESS]
        if physical and not _UNIT_TEXT.search(inspect.getdoc(obj) or ""):
            bad.append((name, physical))
    assert not bad, f"{mod.__name__}: units not stated for {bad}"


def test_unit_rule_can_fail():
    """The docstring rule refuses prose without a unit (a bare "A" or "'s" is not one)."""
    assert not _UNIT_TEXT.search("A run's limit, scaled by the gain.")
    for ok in ("limit (N m)", "period in s", "rate [rad/s]", "time (s)", "dimensionless"):
        assert _UNIT_TEXT.search(ok), ok


def test_every_actuator_spec_is_in_the_flat_api():
    """A problem built in code needs one import: every actuator spec class is attopt.<Name>,
    and all of them follow the one naming rule <Kind>Spec / <Kind>ArraySpec."""
    specs = {name for mod in MODULES if mod.__name__.startswith("attopt.actuators.")
             for name, obj in _public(mod)
             if inspect.isclass(obj) and name.endswith("Spec") and obj.__name__ == name}
    # (old names kept as aliases, e.g. ThrusterSetSpec = ThrusterArraySpec, are not counted)
    assert {"WheelArraySpec", "ThrusterArraySpec", "MagnetorquerArraySpec"} <= specs
    assert specs <= set(attopt.__all__), specs - set(attopt.__all__)
