"""Closed-loop campaigns (kind: simulate): dispersed scenarios through attopt.simulation, random
wheel failures reaching the simulator at their drawn onset, and one run re-created by
``attopt simulate NOMINAL --campaign FILE --run I``."""
import json
from pathlib import Path

import pytest
import yaml

from attopt.problem.yaml_io import read_yaml

from attopt.campaign import execute, load_campaign
from attopt.cli import main

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "problems" / "sim_rw_slew_pd.yaml"


@pytest.fixture(scope="module")
def campaign_file(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cl")
    data = read_yaml(ROOT / "problems" / "campaign_rw_slew_pd.yaml")
    data["nominal"] = str(NOMINAL)
    data["runs"] = 2
    data["overrides"].update({"duration_s": 60, "output.settle_s": 50})
    data["dispersions"]["faults"].update({"probability": 1.0, "items": [1],
                                          "onset_low_s": 10.0, "onset_high_s": 20.0})
    data["output"] = {"plots": False, "history_points": 40}
    p = tmp / "c.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


@pytest.fixture(scope="module")
def result(campaign_file):
    return execute(load_campaign(campaign_file), campaign_file.parent / "out", workers=1,
                   progress=False)


def test_closed_loop_campaign_runs_with_failures_at_the_drawn_onset(result):
    df = result.table()
    assert (df.status == "ok").all(), df.detail.tolist()
    assert (df["draw.faults.failed[1]"] == 1.0).all()
    onset = df["draw.faults.onset_s[1]"]
    assert onset.between(10.0, 20.0).all() and onset.nunique() == 2
    assert (df.fault_events >= 1).all()
    # the dispersed inertias differ and stay physical; the wheels still slew the spacecraft
    assert df["draw.spacecraft.inertia_kg_m2.moment[0]"].nunique() == 2
    assert (df.rate_max_deg_s > 0.5).all()
    h = result.store.histories(0)
    assert h["t_s"][-1] == pytest.approx(60.0) and "pointing_err_deg" in h


def test_the_fault_reaches_the_simulator(campaign_file):
    from attopt.campaign import scenario_of_run
    from attopt.campaign.spec import load_campaign as lc
    c = lc(campaign_file)
    d = c.draw(1)
    assert d.document["faults"] == [{"type": "actuator_failure", "actuator": "reaction_wheels",
                                     "index": 1, "time_s": d.params["faults.onset_s[1]"]}]
    sc = scenario_of_run(campaign_file, 1, nominal=NOMINAL)
    assert type(sc).__name__ == "SimulationScenario"


def test_simulate_recreates_a_campaign_run(result, campaign_file, tmp_path):
    out = tmp_path / "run1"
    code = main(["simulate", str(NOMINAL), "--campaign", str(campaign_file), "--run", "1",
                 "--out", str(out), "--no-plots", "-q"])
    assert code in (0, 1)          # 1: the (short) run may miss the scenario's own requirement
    s = json.loads((out / "summary.json").read_text())
    row = result.table().set_index("run").loc[1]
    injected = [f for f in s["faults"] if f["type"] == "actuator_failure"]
    assert injected and injected[0]["index"] == 1
    assert injected[0]["time_s"] == row["draw.faults.onset_s[1]"]
    assert s["pointing_error"]["after_settle"]["max_deg"] == row.pointing_err_max_deg
    assert s["rate"]["max_deg_s"] == row.rate_max_deg_s
    # effort per input block normalised to its limits (s), never a sum over mixed units
    effort = [c for c in row.index if c.startswith("effort_")]
    assert effort == [f"effort_{name}_s" for name in s["actuator_effort"]]
    for name, a in s["actuator_effort"].items():
        ref = sum(v / m ** 2 for v, m in zip(a["integral_sq"], a["limit"]))
        assert row[f"effort_{name}_s"] == pytest.approx(ref, rel=1e-12)
        assert 0 < ref < 4 * 60.0                       # at most every wheel saturated 60 s
    # a nominal that is not the campaign's is refused
    code = main(["simulate", str(ROOT / "problems" / "sim_detumble_bdot.yaml"), "--campaign",
                 str(campaign_file), "--run", "1", "--out", str(tmp_path / "x")])
    assert code == 2


def test_flight_software_knows_the_nominal_and_the_truth_is_dispersed(campaign_file, tmp_path):
    """Default ``flight_software: nominal``: every run's controller and allocator models are
    the nominal file's, the truth's inertia and wheel torque are the drawn ones; ``drawn``
    gives the flight software the drawn values; the re-created input file carries the
    section, so it runs alone to the campaign's result."""
    from attopt.campaign import reproduce
    from attopt.scenario.loader import any_scenario_from_dict
    from attopt.simulation.build import make_loop
    nominal = read_yaml(NOMINAL)
    c = load_campaign(campaign_file)
    d = c.draw(1).document
    assert d["flight_software"] == {"spacecraft": nominal["spacecraft"],
                                    "actuators": nominal["actuators"]}
    assert d["spacecraft"]["inertia_kg_m2"] != nominal["spacecraft"]["inertia_kg_m2"]
    sc = any_scenario_from_dict(d, "run1.yaml")
    loop = make_loop(sc)
    assert loop.controllers[0].I.tolist() == nominal["spacecraft"]["inertia_kg_m2"]
    assert sc.problem.body.inertia_kg_m2.tolist() != nominal["spacecraft"]["inertia_kg_m2"]
    t_nom = nominal["actuators"][0]["max_torque_Nm"]
    assert (loop.allocation.spec.max_torque_Nm == t_nom).all()
    hw = next(h for _, part, h in loop.hardware.items if part.name == "wheels")
    assert (hw.spec.max_torque_Nm != t_nom).any()             # the truth's drawn torque
    # perfect knowledge, on request
    data = read_yaml(campaign_file)
    data["flight_software"] = "drawn"
    p = tmp_path / "drawn.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    assert "flight_software" not in load_campaign(p).draw(1).document
    # the drawn input file alone reproduces the run (its flight_software section included)
    rec = reproduce(c, 1, tmp_path / "r1")
    alone = read_yaml(tmp_path / "r1" / "input.yaml")
    assert alone["flight_software"] == d["flight_software"]
    from attopt.simulation.run import simulate, summarise
    s = summarise(simulate(any_scenario_from_dict(alone, "input.yaml")))
    assert s["pointing_error"]["after_settle"]["max_deg"] == rec.figures["pointing_err_max_deg"]


def test_flight_software_key_goes_with_simulate_campaigns(tmp_path):
    from attopt.errors import SpecError
    data = {"name": "x", "nominal": str(ROOT / "problems" / "campaign_single_axis_nominal.yaml"),
            "kind": "slew", "seed": 1, "flight_software": "nominal"}
    p = tmp_path / "x.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(SpecError) as e:
        load_campaign(p)
    assert e.value.field == "flight_software"
