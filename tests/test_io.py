"""attopt.io: the one output writer (folder rule, names, atomicity, self-describing columns)."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from attopt.errors import SpecError
from attopt.io import (MAX_NAME_LENGTH, atomic_file, atomic_output_dir, column_names,
                       default_output_dir, prepare_output_dir, sanitise_name, unit_suffix,
                       write_arrays, write_histories, write_json)


# ------------------------------------------------------------------ names

@pytest.mark.parametrize("name,expected", [
    ("b1a_symmetric_180", "b1a_symmetric_180"),
    ("../../x", "x"),
    ("..", "unnamed"),
    ("", "unnamed"),
    ("/etc/passwd", "etc_passwd"),
    ("x\0y", "x_y"),
    ("a b/c\\d", "a_b_c_d"),
    (".hidden", "hidden"),
    ("Ωmega slew", "mega_slew"),   # NFKC keeps Ω non-ASCII: replaced
])
def test_sanitise_name_cases(name, expected):
    assert sanitise_name(name) == expected


def test_long_names_are_cut_and_stay_distinct():
    a, b = "x" * 300, "x" * 299 + "y"
    sa, sb = sanitise_name(a), sanitise_name(b)
    assert len(sa) <= MAX_NAME_LENGTH and len(sb) <= MAX_NAME_LENGTH
    assert sa != sb


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=400))
def test_default_output_dir_never_leaves_results(name):
    p = default_output_dir(name)
    assert p.parent == Path("results")
    assert p.name not in ("", ".", "..") and not p.name.startswith(".")
    assert "/" not in p.name and "\\" not in p.name and "\0" not in p.name
    assert len(p.name) <= MAX_NAME_LENGTH
    # and the resolved path is inside results/
    root = (Path.cwd() / "results").resolve()
    assert root in (Path.cwd() / p).resolve().parents


# ------------------------------------------------------------------ the folder rule

def test_prepare_refuses_before_creating_anything(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("x")
    before = sorted(p.name for p in tmp_path.iterdir())
    cases = [(f, "not a directory"), (full, "not empty"), (f / "sub", "not a directory"),
             (str(tmp_path / "a\0b"), "NUL"), ("", "empty"),
             (tmp_path / ("n" * 300), "too long")]
    for out, msg in cases:
        with pytest.raises(SpecError, match=msg) as info:
            prepare_output_dir(out)
        assert info.value.field == "--out"
    with pytest.raises(SpecError, match="not a directory"):
        prepare_output_dir(f, force=True)        # --force replaces folders only
    assert prepare_output_dir(full, force=True) == full
    assert prepare_output_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert sorted(p.name for p in tmp_path.iterdir()) == before   # nothing created
    link = tmp_path / "link"
    link.symlink_to(full)
    with pytest.raises(SpecError, match="symbolic link"):
        prepare_output_dir(link, force=True)


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs /proc")
def test_unwritable_location_names_the_option():
    with pytest.raises(SpecError, match="cannot create the output directory") as info:
        prepare_output_dir("/proc/x", option="--out")
    assert info.value.field == "--out" and "--out" in str(info.value)


def test_atomic_dir_commits_complete_folder(tmp_path):
    out = tmp_path / "results" / "run"
    with atomic_output_dir(out) as tmp:
        assert tmp.parent == out.parent and not out.exists()
        (tmp / "a.txt").write_text("1")
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]
    assert sorted(p.name for p in out.parent.iterdir()) == ["run"]   # no temporary left
    mask = os.umask(0o022)
    os.umask(mask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~mask      # not mkdtemp's private 0o700


def test_failure_leaves_nothing_not_even_created_parents(tmp_path):
    out = tmp_path / "results" / "deep" / "run"
    with pytest.raises(RuntimeError):
        with atomic_output_dir(out) as tmp:
            (tmp / "half.txt").write_text("x")
            raise RuntimeError("disk full")
    assert list(tmp_path.iterdir()) == []          # no empty results/ behind


def test_force_replaces_atomically_and_refuses_without(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(SpecError, match="not empty"):
        with atomic_output_dir(out):
            pass
    with pytest.raises(RuntimeError):             # a failed forced write keeps the old folder
        with atomic_output_dir(out, force=True) as tmp:
            (tmp / "new.txt").write_text("new")
            raise RuntimeError
    assert sorted(p.name for p in out.iterdir()) == ["old.txt"]
    with atomic_output_dir(out, force=True) as tmp:
        (tmp / "new.txt").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == ["new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_folder_filled_meanwhile_is_not_clobbered(tmp_path):
    out = tmp_path / "o"
    with pytest.raises(SpecError, match="filled by someone else"):
        with atomic_output_dir(out) as tmp:
            (tmp / "mine.txt").write_text("x")
            out.mkdir()
            (out / "theirs.txt").write_text("y")
    assert sorted(p.name for p in out.iterdir()) == ["theirs.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


# ------------------------------------------------------------------ self-describing files

@pytest.mark.parametrize("unit,suffix", [("N m", "Nm"), ("N m s", "Nms"), ("rad/s", "rad_s"),
                                         ("A m^2", "Am2"), ("kg m^2", "kg_m2"), ("-", ""),
                                         ("", ""), ("s", "s"), ("(N m s)", "Nms")])
def test_unit_suffix_matches_problem_file_keys(unit, suffix):
    assert unit_suffix(unit) == suffix


def test_column_names_rule():
    assert column_names("q_BN", 4, "-") == ["q_BN_x", "q_BN_y", "q_BN_z", "q_BN_w"]
    assert column_names("omega_B", 3, "rad/s") == ["omega_B_x_rad_s", "omega_B_y_rad_s",
                                                   "omega_B_z_rad_s"]
    assert column_names("h_w", 4, "N m s") == ["h_w_1_Nms", "h_w_2_Nms", "h_w_3_Nms",
                                               "h_w_4_Nms"]
    assert column_names("h_w", 3, "N m s")[0] == "h_w_1_Nms"      # no frame: indices
    assert column_names("t", None, "s") == ["t_s"]


def test_histories_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    t = np.linspace(0, 1, 7)
    q = rng.normal(size=(7, 4))
    w = rng.normal(size=(7, 3)) * 1e-3
    write_histories(tmp_path / "h", {"t": (t, "s"), "q_BN": (q, "-"), "omega_B": (w, "rad/s"),
                                     "flag": np.arange(7) % 2 == 0})
    lines = (tmp_path / "h.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header == ["t_s", "q_BN_x", "q_BN_y", "q_BN_z", "q_BN_w", "omega_B_x_rad_s",
                      "omega_B_y_rad_s", "omega_B_z_rad_s", "flag"]
    data = np.loadtxt(tmp_path / "h.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 5:8], w, rtol=1e-11)
    np.testing.assert_allclose(data[:, 1:5], q, rtol=1e-11)
    z = np.load(tmp_path / "h.npz")
    assert set(z.files) == {"t_s", "q_BN", "omega_B_rad_s", "flag", "units_json"}
    assert json.loads(str(z["units_json"]))["omega_B_rad_s"] == "rad/s"
    np.testing.assert_array_equal(z["omega_B_rad_s"], w)
    with pytest.raises(SpecError, match="unequal length"):
        write_histories(tmp_path / "bad", {"t": t, "x": t[:-1]})


def test_arrays_of_any_length_and_json(tmp_path):
    write_arrays(tmp_path / "a.npz", {"t": (np.arange(3.0), "s"), "star_t": (np.arange(5.0), "s")})
    z = np.load(tmp_path / "a.npz")
    assert z["t_s"].shape == (3,) and z["star_t_s"].shape == (5,)
    write_json(tmp_path / "s.json", {"a": np.float64(np.nan), "b": np.arange(2), "c": np.bool_(1),
                                     "d": float("inf")})
    assert json.loads((tmp_path / "s.json").read_text()) == {"a": None, "b": [0, 1], "c": True,
                                                             "d": None}


def test_atomic_file_replaces_or_leaves_the_old_file(tmp_path):
    target = tmp_path / "table.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_file(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed mid-write")
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == \
        ["table.csv"]
    with atomic_file(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".") and tmp.suffix == ".tmp"
        tmp.write_text("new")
        assert target.read_text() == "old"              # not visible before the rename
    assert target.read_text() == "new" and len(list(tmp_path.iterdir())) == 1
    mask = os.umask(0o022)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask   # not mkstemp's 0600
