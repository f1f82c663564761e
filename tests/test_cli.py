"""The ``attopt`` command line as one house: shared options, output rule, evidence, logging."""
from __future__ import annotations

import json
import logging
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

import attopt.cli.estimate as est_cli
import attopt.mpc.slew as slew_pkg
from attopt.cli import build_parser, main
from attopt.cli.check import FILE_KINDS, FileKind, detect_kind, register_file_kind
from attopt.cli.common import configure_logging
from attopt.errors import SolverFailed

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
B1A = PROBLEMS / "b1a_symmetric_180.yaml"
EST = PROBLEMS / "estimation_leo_slew.yaml"


def _yaml(tmp_path, src, name="p.yaml", **edits):
    d = yaml.safe_load(src.read_text())
    for path, value in edits.items():
        node = d
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    f = tmp_path / name
    f.write_text(yaml.safe_dump(d))
    return f


def _no_solve(*a, **k):
    raise AssertionError("nothing may be solved or flown when the input or --out is unusable")


# ------------------------------------------------------------------ shared options

def test_every_command_has_verbose_and_quiet(capsys):
    from attopt.cli import COMMAND_MODULES
    names = [m.rsplit(".", 1)[1] for m in COMMAND_MODULES]
    assert {"solve", "check", "estimate", "campaign", "simulate"} <= set(names)
    for name in names:                                  # through the public --help text
        with pytest.raises(SystemExit) as e:
            main([name, "--help"])
        assert e.value.code == 0
        text = capsys.readouterr().out
        assert "-v, --verbose" in text and "-q, --quiet" in text, name
    parser = build_parser()
    a = parser.parse_args(["-v", "check", "x.yaml"])
    assert a.verbose == 1
    a = parser.parse_args(["check", "x.yaml", "-vv"])
    assert a.verbose == 2


def test_logging_levels(monkeypatch):
    class Tty:
        def isatty(self):
            return True

        def write(self, s):
            pass

        def flush(self):
            pass

    class Pipe(Tty):
        def isatty(self):
            return False

    assert configure_logging(0, False, Pipe()) == logging.WARNING     # silent in pipelines
    assert configure_logging(0, False, Tty()) == logging.INFO         # progress on a terminal
    assert configure_logging(1, False, Pipe()) == logging.INFO
    assert configure_logging(2, False, Pipe()) == logging.DEBUG
    assert logging.getLogger("attopt.ipopt").isEnabledFor(logging.DEBUG)
    assert configure_logging(2, True, Tty()) == logging.ERROR
    assert not logging.getLogger("attopt.ipopt").isEnabledFor(logging.DEBUG)
    handlers = [h for h in logging.getLogger("attopt").handlers if h.name == "attopt-cli"]
    assert len(handlers) == 1                                         # idempotent


# ------------------------------------------------------------------ check: any file kind

@pytest.mark.parametrize("path", sorted(PROBLEMS.glob("*.yaml")), ids=lambda p: p.name)
def test_check_accepts_every_shipped_file(path, capsys):
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr()
    assert "OK" in out.out and out.err == ""


def test_check_dispatch_by_content(tmp_path, capsys):
    assert detect_kind({"spacecraft": {}, "objective": {}}).name == "problem"
    assert detect_kind({"sensors": {}, "estimator": {}, "seed": 1}).name == "scenario"
    closed_loop = {k: {} for k in ("name", "seed", "duration_s", "orbit", "spacecraft",
                                   "actuators", "initial", "manoeuvre", "controller",
                                   "estimator", "simulation", "output")}
    assert detect_kind(closed_loop).name == "scenario"
    # a problem missing most keys is still checked by the problem loader
    f = tmp_path / "partial.yaml"
    f.write_text("name: x\nspacecraft: {inertia_kg_m2: [1, 1, 1]}\n")
    assert main(["check", str(f)]) == 2
    err = capsys.readouterr().err
    assert "partial.yaml" in err and "missing" in err and err.count("\n") == 1
    f.write_text("foo: 1\nbar: 2\n")
    assert main(["check", str(f)]) == 2
    assert "cannot tell what kind of file" in capsys.readouterr().err
    f.write_text("- 1\n- 2\n")
    assert main(["check", str(f)]) == 2
    assert "mapping" in capsys.readouterr().err
    assert main(["check", str(EST), "--kind", "nonsense"]) == 2
    assert "--kind" in capsys.readouterr().err


def test_check_describes_a_campaign(capsys):
    f = PROBLEMS / "campaign_b1b_open_loop.yaml"
    doc = yaml.safe_load(f.read_text())
    assert main(["check", str(f)]) == 0
    out = capsys.readouterr().out
    assert f"{doc['runs']} runs, seed {doc['seed']}" in out and doc["nominal"] in out
    assert all(path in out for path in doc["dispersions"])


def test_check_registry_is_extensible(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("attopt.cli.check.FILE_KINDS", list(FILE_KINDS))
    register_file_kind(FileKind("toy", "toy file", ("toy_key", "sensors"),
                                "tests.test_cli:_load_toy"))
    f = tmp_path / "t.yaml"
    f.write_text("toy_key: 1\nsensors: {}\n")
    assert detect_kind(yaml.safe_load(f.read_text())).name == "toy"
    assert main(["check", str(f)]) == 0
    assert "toy file 'toy'" in capsys.readouterr().out


@pytest.mark.parametrize("command,path,runs_with", [
    ("solve", EST, "attopt estimate"),
    ("estimate", B1A, "attopt solve"),
    ("solve", PROBLEMS / "sim_rw_slew_pd.yaml", "attopt simulate"),
    ("solve", PROBLEMS / "campaign_b1b_open_loop.yaml", "attopt campaign"),
    ("campaign", PROBLEMS / "campaign_single_axis_nominal.yaml", "attopt solve")])
def test_a_file_of_another_kind_names_the_command_that_runs_it(command, path, runs_with,
                                                               tmp_path, capsys):
    out = tmp_path / "o"
    assert main([command, str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{runs_with} {path}" in err and "not a" in err
    assert not out.exists()


class _Toy:
    name = "toy"


def _load_toy(path):
    return _Toy()


# ------------------------------------------------------------------ output paths (issue 13.4)

def test_solve_refuses_a_taken_out_at_once(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(slew_pkg, "solve", _no_solve)
    blocker = tmp_path / "EXISTING_FILE"
    blocker.write_text("x")
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep").write_text("x")
    for out, msg in ((blocker, "not a directory"), (full, "not empty"),
                     (blocker / "sub", "cannot create")):
        assert main(["solve", str(B1A), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert msg in err and "--out" in err and err.count("\n") == 1 and "Traceback" not in err
    assert blocker.read_text() == "x" and (full / "keep").read_text() == "x"


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs /proc")
def test_estimate_out_in_proc_names_the_option_before_flying(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(est_cli, "run_scenario", _no_solve)
    assert main(["estimate", str(EST), "--out", "/proc/x"]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "cannot create the output directory" in err


@pytest.mark.parametrize("name", ["../../x", "..", "", "/abs/olute", "x\0y", "n" * 300])
def test_default_output_stays_in_results(name, tmp_path, monkeypatch, capsys):
    """Hostile problem names: either refused (exit 2, nothing written) or the default folder is
    results/<sanitised name>, inside results/, and nothing else is written."""
    def fail(problem, **kw):
        raise SolverFailed("stub failure", status="Stub")
    monkeypatch.setattr(slew_pkg, "solve", fail)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    f = _yaml(tmp_path, B1A, name="hostile.yaml")
    d = yaml.safe_load(f.read_text())
    d["name"] = name
    f.write_text(yaml.safe_dump(d))
    code = main(["solve", str(f)])
    capsys.readouterr()
    assert code in (1, 2)
    entries = sorted(p.relative_to(work).as_posix() for p in work.rglob("*"))
    if code == 2:
        assert entries == []
    else:
        assert len(entries) == 3 and entries[0] == "results", entries
        folder = Path(entries[1])
        assert folder.parent == Path("results") and not folder.name.startswith(".")
        assert entries[2] == f"{folder}/summary.json"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["work", f.name])


def test_invalid_problem_leaves_no_results_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    f = _yaml(tmp_path, B1A, spacecraft__inertia_kg_m2=[1, -1, 1])
    assert main(["solve", str(f)]) == 2
    assert "inertia_kg_m2" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.yaml"]


# ------------------------------------------------------------------ failures leave evidence

def test_failed_solve_writes_evidence(tmp_path, capsys):
    """B1a with t_f capped at 1 s (the published optimum is 3.24 s): the cap binds, exit 1,
    and the folder says why."""
    f = _yaml(tmp_path, B1A, objective__max_final_time_s=1.0, solver__multistart=2,
              solver__intervals=20)
    out = tmp_path / "o"
    assert main(["solve", str(f), "--out", str(out), "--no-plots"]) == 1
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 2 and "hint:" in lines[1] and "max_final_time_s" in lines[1]
    s = json.loads((out / "summary.json").read_text())
    assert s["success"] is False and s["failed_stage"] == "multistart"
    assert "objective.max_final_time_s" in s["binding_constraints"]
    assert s["final_time_s"] == pytest.approx(1.0, rel=1e-6)
    assert len(s["multistart"]) == 2 and all(r["status"] for r in s["multistart"])
    assert "no initial guess converged" in s["failure"]
    assert s["eigenaxis_time_s"] > 3.0                       # the hint's figure: > cap
    hdr = (out / "trajectory.csv").read_text().splitlines()[0]
    assert hdr.startswith("t_s,q_BN_x,q_BN_y,q_BN_z,q_BN_w,omega_B_x_rad_s")
    assert (out / "dense.npz").exists() and (out / "inputs.csv").exists()


def test_successful_solve_summary_is_self_describing(tmp_path, capsys):
    out = tmp_path / "res" / "rw"
    f = _yaml(tmp_path, PROBLEMS / "rw_pyramid_min_time.yaml", solver__intervals=30,
              solver__multistart=2)
    assert main(["solve", str(f), "--out", str(out), "--no-plots", "-q"]) == 0
    cap = capsys.readouterr()
    assert cap.err == ""
    s = json.loads((out / "summary.json").read_text())
    # every unit-carrying entry names its unit, violations per kind with the unit in the key
    for name, c in s["constraints"].items():
        assert set(c) == {"kind", "unit", "limit", "margin", "violation", "relative_margin"}
    assert s["constraints"]["state:h_w"]["unit"] == "N m s"
    assert s["constraints"]["input:tau_w"]["unit"] == "N m"
    assert {"state:h_w_Nms", "input:tau_w_Nm"} <= set(s["max_constraint_violation"])
    # the momentum limit binds (README: momentum-limited) and is reported as binding
    assert "state:h_w" in s["binding_constraints"]
    h = np.load(out / "trajectory.npz")
    assert {"t_s", "q_BN", "omega_B_rad_s", "h_w_Nms"} <= set(h.files)
    hdr = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert [c for c in hdr if c.startswith("h_w")] == [f"h_w_{i}_Nms" for i in range(1, 5)]
    # margins agree with the written histories (independent recomputation from the CSV)
    d = np.loadtxt(out / "dense.csv", delimiter=",", skiprows=1)
    cols = (out / "dense.csv").read_text().splitlines()[0].split(",")
    hw = d[:, [cols.index(f"h_w_{i}_Nms") for i in range(1, 5)]]
    lim = s["constraints"]["state:h_w"]["limit"]
    assert s["constraints"]["state:h_w"]["margin"] == pytest.approx(lim - np.abs(hw).max(),
                                                                    abs=1e-9)
    # --force replaces atomically, without it the folder is refused
    assert main(["solve", str(f), "--out", str(out), "--no-plots", "-q"]) == 2
    assert "not empty" in capsys.readouterr().err


def test_progress_only_when_asked(tmp_path, capsys):
    f = _yaml(tmp_path, B1A, solver__multistart=2, solver__intervals=20)
    assert main(["solve", str(f), "--out", str(tmp_path / "a"), "--no-plots"]) == 0
    assert capsys.readouterr().err == ""          # non-TTY: no chatter
    assert main(["solve", str(f), "--out", str(tmp_path / "b"), "--no-plots", "-v"]) == 0
    err = capsys.readouterr().err
    assert "start 1 of 2" in err and "start 2 of 2" in err and "elapsed" in err


def test_ipopt_output_only_with_vv(tmp_path, capfd):
    f = _yaml(tmp_path, B1A, solver__multistart=1, solver__intervals=20)
    assert main(["solve", str(f), "--out", str(tmp_path / "a"), "--no-plots", "-v"]) == 0
    cap = capfd.readouterr()
    assert "start 1 of 1" in cap.err and not re.search(r"iter\s+objective\s+inf_pr",
                                                        cap.err + cap.out)
    assert main(["solve", str(f), "--out", str(tmp_path / "b"), "--no-plots", "-vv"]) == 0
    cap = capfd.readouterr()
    assert re.search(r"iter\s+objective\s+inf_pr", cap.err + cap.out)   # IPOPT's own table


def test_campaign_verbosity(tmp_path, capsys):
    """-q: nothing on stdout, the unmet requirement on stderr, exit 1; -v on a pipe: progress
    lines with runs done, failures and ETA; default on a pipe: the summary only."""
    camp = tmp_path / "c.yaml"
    camp.write_text(yaml.safe_dump({
        "name": "v", "nominal": str(PROBLEMS / "campaign_single_axis_nominal.yaml"),
        "kind": "slew", "seed": 3, "runs": 4, "slew": {"mode": "eigenaxis"},
        "dispersions": {"spacecraft.inertia_kg_m2": {
            "type": "inertia", "moments_half_width_fraction": [0, 0, 0.2]}},
        "requirements": [{"figure": "eigenaxis_time_s", "max": 100.0}],
        "output": {"plots": False}}))
    args = ["campaign", str(camp), "--workers", "1"]
    assert main(args + ["--out", str(tmp_path / "a"), "-q"]) == 1    # 4 runs show no 99.73 %
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err.count("\n") == 1 and "not met" in cap.err
    assert main(args + ["--out", str(tmp_path / "b"), "-v"]) == 1
    cap = capsys.readouterr()
    assert "runs 4/4 done, 0 failed" in cap.err and "ETA" in cap.err
    assert "eigenaxis_time_s: mean" in cap.out
    assert main(args + ["--out", str(tmp_path / "c")]) == 1
    cap = capsys.readouterr()
    assert cap.err == "" and "requirement" in cap.out


def test_estimate_default_out_and_force(tmp_path, monkeypatch, capsys):
    d = yaml.safe_load(EST.read_text())
    d["duration_s"] = 20
    d["output"]["settle_s"] = 5
    d["name"] = "../escape"
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    work = tmp_path / "w"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main(["estimate", str(f), "--no-plots"]) == 0
    assert sorted(p.name for p in (work / "results").iterdir()) == ["escape"]
    hdr = (work / "results" / "escape" / "history.csv").read_text().splitlines()[0]
    assert hdr.startswith("t_s,err_B_x_rad,err_B_y_rad,err_B_z_rad,sigma_B_x_rad")
    assert main(["estimate", str(f), "--no-plots"]) == 2
    assert main(["estimate", str(f), "--no-plots", "--force"]) == 0
    capsys.readouterr()
