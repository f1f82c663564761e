"""Write an :class:`~attopt.scenario.run.EstimationRun` to a folder, all or nothing, through the
project's one writer (:mod:`attopt.io`: atomic folder, output-folder rule, named columns).

Files
-----
``history.npz``   every time history (record epochs, per-sensor epochs, Wahba epochs), each
                  array named with its unit (``err_B_rad``, ``star_tracker_t_s``), plus
                  ``units_json`` and ``status_codes``
``history.csv``   the record epochs, columns named with frame and unit (``err_B_x_rad``,
                  ``bias_est_B_z_rad_s``, ``q_est_BN_w``)
``summary.json``  RMS / max error per axis (after ``settle_s``), bias, sensor availability,
                  Wahba error (SI units, arcsec copies for reading)
``error.png``, ``bias.png``, ``sensors.png``  plots of :mod:`attopt.plots.estimation`
"""
from __future__ import annotations

import math

import numpy as np

from attopt.io import atomic_output_dir, prepare_output_dir, write_arrays, write_histories, \
    write_json
from attopt.scenario.run import STATUS_CODES, EstimationRun

__all__ = ["summarise", "write_outputs", "check_output_dir"]

AXES = ("x", "y", "z")
RAD2ARCSEC = 180 * 3600 / math.pi


def _axes(v):
    return {a: float(x) for a, x in zip(AXES, v)}


def summarise(run: EstimationRun) -> dict:
    """The ``summary.json`` content as a dict (SI units; arcsec copies for reading)."""
    sc = run.scenario
    ok = run.t_s >= sc.settle_s
    e = run.err_B_rad[ok]
    rms = np.sqrt(np.mean(e ** 2, 0))
    mx = np.max(np.abs(e), 0)
    inside = np.mean(np.abs(e) <= 3 * run.sigma_B_rad[ok], 0)
    s = {
        "scenario": sc.name, "source": sc.source, "status": "completed", "seed": sc.seed,
        "duration_s": sc.duration_s, "profile": sc.profile, "settle_s": sc.settle_s,
        "attitude_error": {
            "frame": "B (rotation vector from the estimate to the truth)",
            "rms_rad": _axes(rms), "max_abs_rad": _axes(mx),
            "rms_arcsec": _axes(rms * RAD2ARCSEC), "max_abs_arcsec": _axes(mx * RAD2ARCSEC),
            "final_rad": _axes(run.err_B_rad[-1]),
            "fraction_within_3sigma": _axes(inside),
            "mean_filter_sigma_rad": _axes(run.sigma_B_rad[ok].mean(0)),
        },
        "gyro_bias": {
            "frame": "B",
            "final_estimate_rad_s": _axes(run.bias_est_B[-1]),
            "final_true_rad_s": _axes(run.bias_true_B[-1]),
            "final_error_rad_s": _axes(run.bias_true_B[-1] - run.bias_est_B[-1]),
            "final_sigma_rad_s": _axes(run.bias_sigma_B[-1]),
        },
        "sensors": {"gyro": {"samples": int(run.gyro_valid.size),
                             "available_fraction": float(run.gyro_valid.mean())}},
        "analytic": run.analytic,
    }
    for name, d in run.sensors.items():
        acc = (d["status"] == 1) & (d["t_s"] >= sc.settle_s)
        quat = name == "star_tracker"
        s["sensors"][name] = {
            "samples": int(d["valid"].size), "available_fraction": float(d["valid"].mean()),
            "accepted": d["accepted"], "rejected_by_gate": d["rejected"],
            "missing": d["missing"], "filter_resets": d["resets"],
            "mean_nis_after_settle": float(np.mean(d["nis"][acc])) if acc.any() else None,
            "expected_nis": 3 if quat else 2}
    if run.wahba is not None:
        w = run.wahba
        ev = w["err_rad"][np.isfinite(w["err_rad"])]
        rms_w = float(np.sqrt(np.mean(ev ** 2))) if ev.size else None
        s["wahba"] = {"method": w["method"], "sensors": w.get("sensors", []),
                      "epochs": int(w["valid"].size),
                      "valid_fraction": float(np.mean(w["valid"])),
                      "rms_error_rad": rms_w,
                      "rms_error_arcsec": rms_w * RAD2ARCSEC if rms_w is not None else None,
                      "max_error_rad": float(ev.max()) if ev.size else None}
    return s


def _plots(run: EstimationRun, d):
    from attopt.plots.estimation import plot_estimation
    return plot_estimation(run, d)


def _write_all(run: EstimationRun, d, plots: bool):
    arrays = {"t": (run.t_s, "s"), "q_true_BN": run.q_true_BN, "q_est_BN": run.q_est_BN,
              "err_B": (run.err_B_rad, "rad"), "sigma_B": (run.sigma_B_rad, "rad"),
              "bias_true_B": (run.bias_true_B, "rad/s"),
              "bias_est_B": (run.bias_est_B, "rad/s"),
              "bias_sigma_B": (run.bias_sigma_B, "rad/s"), "gyro_valid": run.gyro_valid}
    for n, s in run.sensors.items():
        arrays[f"{n}_t"] = (s["t_s"], "s")
        arrays[f"{n}_valid"] = s["valid"]
        arrays[f"{n}_status"] = s["status"]
        arrays[f"{n}_nis"] = s["nis"]
    if run.wahba is not None:
        w = run.wahba
        arrays.update({"wahba_t": (w["t_s"], "s"), "wahba_q_BN": w["q_BN"],
                       "wahba_valid": w["valid"], "wahba_flags": w["flags"],
                       "wahba_err": (w["err_rad"], "rad")})
    arrays["status_codes"] = np.array(list(STATUS_CODES.keys()))
    write_arrays(d / "history.npz", arrays)
    record = {k: arrays[k] for k in ("t", "err_B", "sigma_B", "bias_est_B", "bias_true_B",
                                     "bias_sigma_B", "q_true_BN", "q_est_BN")}
    write_histories(d / "history", record, npz=False)
    summary = summarise(run)
    if plots:
        files = _plots(run, d)
        summary["plots"] = sorted(f.name for f in files)
    write_json(d / "summary.json", summary)
    return summary


def check_output_dir(out_dir, *, force: bool = False):
    """``out_dir`` as a Path if outputs may go there (see :func:`attopt.io.prepare_output_dir`:
    absent or an empty folder, or a non-empty one with ``force``); else
    :class:`~attopt.errors.SpecError` naming ``--out``. Cheap, creates nothing: the CLI calls it
    before flying the scenario."""
    return prepare_output_dir(out_dir, force=force)


def write_outputs(run: EstimationRun, out_dir, *, force: bool = False, plots: bool = True):
    """Write all outputs to ``out_dir`` atomically; returns the summary dict.

    ``out_dir`` must not exist or be empty, unless ``force`` (then it is replaced atomically,
    see :mod:`attopt.io`).
    """
    with atomic_output_dir(out_dir, force=force) as tmp:
        return _write_all(run, tmp, plots)
