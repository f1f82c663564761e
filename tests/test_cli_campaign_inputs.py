"""Bad or unlucky inputs of the simulate/campaign commands end in a clear message and an exit
code, never a traceback: a missed requirement with --json, --campaign of another kind, a
requirement on a bookkeeping column, malformed override paths, extra sensors with a bad rate or
an unknown type."""
import copy
from pathlib import Path

import pytest
import yaml

from attopt.problem.yaml_io import read_yaml

from attopt.campaign import execute, load_campaign
from attopt.cli import main
from attopt.errors import SpecError
from attopt.scenario.loader import any_scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"


def test_simulate_json_with_a_missed_requirement_exits_1(tmp_path, capsys):
    d = read_yaml(PROBLEMS / "sim_rw_slew_pd.yaml")
    d.update(duration_s=20)
    d["output"].update(settle_s=10, pointing_requirement_deg=1e-9)
    p = tmp_path / "miss.yaml"
    p.write_text(yaml.safe_dump(d))
    code = main(["simulate", str(p), "--out", str(tmp_path / "o"), "--json", "--no-plots",
                 "-q"])
    assert code == 1
    assert "not met" in capsys.readouterr().err


def test_simulate_campaign_of_another_kind_is_a_named_error(tmp_path, capsys):
    code = main(["simulate", str(PROBLEMS / "estimation_leo_slew.yaml"), "--campaign",
                 str(PROBLEMS / "campaign_estimation_leo.yaml"), "--run", "0", "--out",
                 str(tmp_path / "o")])
    assert code == 2
    err = capsys.readouterr().err
    assert "--campaign" in err and "Traceback" not in err


def test_requirement_on_a_bookkeeping_column_fails_cleanly(tmp_path):
    data = {"name": "sa", "nominal": str(PROBLEMS / "campaign_single_axis_nominal.yaml"),
            "kind": "slew", "seed": 3, "runs": 2, "slew": {"mode": "eigenaxis"},
            "dispersions": {"spacecraft.inertia_kg_m2": {
                "type": "inertia", "moments_half_width_fraction": [0, 0, 0.2]}},
            "requirements": [{"figure": "detail", "max": 1.0}],
            "output": {"plots": False}}
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(data))
    res = execute(load_campaign(p), tmp_path / "out", workers=1, progress=False)
    (chk,) = res.requirement_checks()
    assert chk["passed"] is False and "no figure 'detail'" in chk["detail"]


def test_malformed_override_path_names_the_campaign_file(tmp_path):
    data = {"name": "sa", "nominal": str(PROBLEMS / "campaign_single_axis_nominal.yaml"),
            "kind": "slew", "seed": 3, "overrides": {"a..b": 1}}
    p = tmp_path / "bad_override.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(SpecError) as e:
        load_campaign(p)
    assert e.value.field == "overrides.a..b" and "bad_override.yaml" in str(e.value)


@pytest.mark.parametrize("extra, field, text", [
    ({"type": "cosine_sun", "rate_hz": 0}, "sensors.extra[0].rate_hz", "> 0"),
    ({"type": "foo"}, "sensors.extra[0]", "unknown sensor type 'foo'"),
])
def test_extra_sensor_errors_name_the_field(extra, field, text):
    d = read_yaml(PROBLEMS / "estimation_leo_slew.yaml")
    d = copy.deepcopy(d)
    d["sensors"]["extra"] = [extra]
    with pytest.raises(SpecError) as e:
        any_scenario_from_dict(d, "x.yaml")
    assert e.value.field == field and text in str(e.value), str(e.value)
    assert "actuator" not in str(e.value)


def test_magnitude_rules_written_inside_optional_fields_apply(tmp_path):
    """A campaign's own magnitude range (|x| <= 1e300, no lower limit) holds for its optional
    numbers too: a requirement bound of 1e-13 (e.g. a tiny error in rad) is accepted."""
    data = {"name": "sa", "nominal": str(PROBLEMS / "campaign_single_axis_nominal.yaml"),
            "kind": "slew", "seed": 3,
            "requirements": [{"figure": "final_time_s", "max": 1e-13}]}
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump(data))
    assert load_campaign(p).requirements[0].max == 1e-13


@pytest.mark.parametrize("dispersion, field", [
    ({"type": "failure", "probability": 1.0, "set_to": "abc"}, "dispersions.intervals.set_to"),
    ({"type": "uniform_integer", "low": -5, "high": 3}, "dispersions.intervals.low"),
])
def test_values_a_dispersion_will_write_are_validated_at_load(tmp_path, dispersion, field):
    """A failure's set_to and the ends of a uniform_integer are checked through the nominal's
    loader when the campaign is loaded, not discovered run after run."""
    nominal = read_yaml(PROBLEMS / "campaign_single_axis_nominal.yaml")
    assert "intervals" in nominal.get("solver", {}), "the nominal sets solver.intervals"
    data = {"name": "sa", "nominal": str(PROBLEMS / "campaign_single_axis_nominal.yaml"),
            "kind": "slew", "seed": 3, "dispersions": {"solver.intervals": dispersion}}
    p = tmp_path / "d.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(SpecError) as e:
        load_campaign(p)
    assert e.value.field == field.replace("intervals", "solver.intervals")
