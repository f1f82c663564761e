"""Plots: the sky map is equal-area with true-size cones; files are created where asked;
the animation uses whichever writer exists and says when none does."""
from __future__ import annotations

import dataclasses
import logging

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from attopt.mpc.slew import solve  # noqa: E402
from attopt.plots import sky  # noqa: E402
from attopt.plots.slew import animate_solution, cone_angles, plot_solution  # noqa: E402
from attopt.problem.examples import bilimoria_wie_180  # noqa: E402
from attopt.problem.spec import Cone, ConeKind  # noqa: E402


@pytest.fixture(scope="module")
def coned():
    """B1a on a coarse grid with a keep-out cone around -z_N for the +x_B boresight."""
    p = bilimoria_wie_180(intervals=20, multistart=1)
    cone = Cone("below", ConeKind.KEEP_OUT, [1, 0, 0], [0, 0, -1], np.radians(20))
    return solve(dataclasses.replace(p, cones=(cone,), name="b1a_coned"))


def test_cone_boundary_is_at_the_half_angle():
    d = np.array([0.3, -0.5, 0.81])
    d /= np.linalg.norm(d)
    b = sky.cone_boundary(d, np.radians(35.0))
    np.testing.assert_allclose(np.linalg.norm(b, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.degrees(np.arccos(b @ d)), 35.0, atol=1e-9)


def test_lon_lat_closed_forms():
    lon, lat = sky.lon_lat(np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, -1e-12, 0]]))
    np.testing.assert_allclose(lon[:2], [0, np.pi / 2], atol=1e-12)
    assert lat[2] == pytest.approx(np.pi / 2) and lon[3] == pytest.approx(-np.pi, abs=1e-9)


def _projected_area(ax, d, alpha):
    lon, lat = sky.lon_lat(sky.cone_boundary(d, alpha, n=2001))
    xy = ax.transProjection.transform(np.column_stack([lon, lat]))
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))


def test_sky_map_is_equal_area_with_true_size_cones():
    """A 15 deg cone covers the same map area at the equator and at 60 deg declination (an
    RA/Dec rectangle would double it), and the area is the cap's solid angle scaled by the
    projection's total area (4 pi sr -> the Hammer ellipse)."""
    fig = plt.figure()
    ax = sky.sky_axes(fig)
    alpha = np.radians(15)
    a0 = _projected_area(ax, [1, 0, 0], alpha)
    a60 = _projected_area(ax, [0.5 * np.cos(0.3), 0.5 * np.sin(0.3), np.sqrt(3) / 2], alpha)
    assert a60 == pytest.approx(a0, rel=2e-3)
    ellipse = np.pi * 2 * np.sqrt(2) * np.sqrt(2)          # Hammer: semi-axes 2 sqrt2, sqrt2
    cap = 2 * np.pi * (1 - np.cos(alpha))
    assert a0 == pytest.approx(cap / (4 * np.pi) * ellipse, rel=2e-3)
    plt.close(fig)


def test_plot_solution_creates_its_folder(coned, tmp_path):
    out = tmp_path / "a" / "b"
    files = plot_solution(coned, out)
    names = {f.name for f in files}
    assert {"attitude.png", "rates.png", "inputs.png", "sky.png", "cones.png"} == names
    assert all(f.parent == out and f.stat().st_size > 1000 for f in files)


def test_cone_angle_respects_the_limit(coned):
    """The quantity the cones.png panel shows (cone_angles), against the same angle recomputed
    here from the dense trajectory through the DCM (not the plot's quaternion rotation): the
    boresight never comes within the half-angle of the keep-out direction."""
    from attopt.dynamics.quaternion import quat_to_dcm
    c = coned.problem.cones[0]
    layout = coned.problem.plant().x_layout
    q = np.asarray(coned.verification.x_fine)[:, layout["q_BN"]]
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    b = np.array([quat_to_dcm(qk).T @ c.boresight_B for qk in q])     # C_BN' maps B -> N
    ang = np.arccos(np.clip(b @ c.direction_N, -1, 1))
    t, shown = cone_angles(coned)
    np.testing.assert_allclose(shown[c.name], ang, atol=1e-9)
    assert t.shape == ang.shape and t[-1] == pytest.approx(coned.final_time_s)
    assert ang.min() >= c.half_angle_rad - 1e-5
    assert coned.summary()["constraints"]["keep_out:below"]["margin"] == pytest.approx(
        ang.min() - c.half_angle_rad, abs=1e-6)


def test_animation_with_the_available_writer(coned, tmp_path, monkeypatch, caplog):
    w = sky.animation_writer()
    if w is None:
        pytest.skip("no matplotlib animation writer on this machine")
    path = animate_solution(coned, tmp_path, frames=4, fps=4)
    assert path.suffix == w[1] and path.stat().st_size > 1000
    if w[0] == "pillow":
        from PIL import Image
        assert Image.open(path).n_frames >= 2
    monkeypatch.setattr(sky, "animation_writer", lambda: None)
    with caplog.at_level(logging.WARNING, logger="attopt"):
        assert animate_solution(coned, tmp_path / "none", frames=4) is None
    assert "neither the ffmpeg nor the pillow" in caplog.text


def test_solution_save_round_trip(coned, tmp_path):
    s = coned.save(tmp_path / "o", plots=False)
    csv = np.loadtxt(tmp_path / "o" / "trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(csv[:, 0], coned.t, rtol=1e-11)
    cols = (tmp_path / "o" / "trajectory.csv").read_text().splitlines()[0].split(",")
    w = csv[:, [cols.index(f"omega_B_{c}_rad_s") for c in "xyz"]]
    np.testing.assert_allclose(w, coned.x["omega_B"], rtol=1e-10, atol=1e-14)
    assert s["objective_unit"] == "s" and s["final_time_s"] == coned.final_time_s


def test_estimation_plots_create_their_folder(tmp_path):
    import yaml

    from attopt.plots.estimation import plot_estimation
    from attopt.scenario import run_scenario, scenario_from_dict
    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    d = yaml.safe_load((root / "problems" / "estimation_leo_slew.yaml").read_text())
    d["duration_s"], d["output"]["settle_s"] = 20, 5
    run = run_scenario(scenario_from_dict(d, "short.yaml"))
    files = plot_estimation(run, tmp_path / "x" / "y")
    assert {f.name for f in files} == {"error.png", "bias.png", "sensors.png"}
    assert all(f.stat().st_size > 1000 for f in files)
