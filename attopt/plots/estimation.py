"""PNG plots of an estimation run (:class:`~attopt.scenario.run.EstimationRun`).

``plot_estimation(run, out_dir) -> list[Path]`` creates ``out_dir`` if needed and writes:

* ``error.png`` -- MEKF attitude error per body axis (arcsec) with the filter's +-3 sigma,
  zoomed on the steady state, and below it the total error angle of the MEKF and of the
  per-epoch Wahba solution on a log scale over the whole run, so the initial transient and the
  converged level are both readable;
* ``bias.png`` -- gyro-bias estimation error (truth - estimate, deg/h) per axis with the
  filter's +-3 sigma band;
* ``sensors.png`` -- sensor validity and the MEKF update outcome over time.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from attopt.plots._common import pyplot as _plt
from attopt.plots._common import save as _save

__all__ = ["plot_estimation"]

AXES = ("x", "y", "z")
RAD2ARCSEC = 180 * 3600 / math.pi
RAD_S2DEG_H = 180 / math.pi * 3600


def plot_estimation(run, out_dir) -> list:
    """Write the PNG plots listed in the module docstring into ``out_dir`` (created if
    missing); returns their paths. Time in s, attitude errors in arcsec (body axes), bias in
    deg/h."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = run.t_s
    settle = run.scenario.settle_s
    files = []

    fig, ax = plt.subplots(4, 1, sharex=True, figsize=(8, 9),
                           gridspec_kw={"height_ratios": [1, 1, 1, 1.3]})
    for i, a in enumerate(AXES):
        s3 = 3 * run.sigma_B_rad[:, i] * RAD2ARCSEC
        ax[i].plot(t, run.err_B_rad[:, i] * RAD2ARCSEC, lw=0.8, label="MEKF error")
        ax[i].plot(t, s3, "r--", lw=0.8, label="±3σ (filter)")
        ax[i].plot(t, -s3, "r--", lw=0.8)
        steady = np.abs(run.err_B_rad[t >= settle, i])
        lim = np.nanpercentile(steady, 99.5) if steady.size else np.nanmax(
            np.abs(run.err_B_rad[:, i]))
        lim = 4 * float(lim) * RAD2ARCSEC + 1e-9
        ax[i].set_ylim(-lim, lim)
        ax[i].set_ylabel(f"{a}_B (arcsec)")
        ax[i].grid(alpha=0.3)
    ax[0].legend(loc="upper right", fontsize=8)
    ax[0].set_title(f"{run.scenario.name}: attitude error (steady state zoom above; "
                    f"settle {settle:g} s)")
    total = np.linalg.norm(run.err_B_rad, axis=1) * RAD2ARCSEC
    ax[3].semilogy(t, np.maximum(total, 1e-6), lw=0.9, label="MEKF")
    if run.wahba is not None and np.any(np.isfinite(run.wahba["err_rad"])):
        w = run.wahba
        ok = np.isfinite(w["err_rad"])
        ax[3].semilogy(w["t_s"][ok], np.maximum(w["err_rad"][ok] * RAD2ARCSEC, 1e-6), ".",
                       ms=2, alpha=0.6, label=f"Wahba ({w['method']}, per epoch)")
    ax[3].semilogy(t, 3 * np.linalg.norm(run.sigma_B_rad, axis=1) * RAD2ARCSEC, "r--", lw=0.8,
                   label="3σ (filter, norm)")
    ax[3].axvline(settle, color="k", ls=":", lw=0.8)
    ax[3].set_ylabel("error angle (arcsec, log)")
    ax[3].set_xlabel("t (s)")
    ax[3].grid(alpha=0.3, which="both")
    ax[3].legend(loc="upper right", fontsize=8)
    files.append(_save(fig, out / "error.png"))

    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    err = (run.bias_true_B - run.bias_est_B) * RAD_S2DEG_H
    s3 = 3 * run.bias_sigma_B * RAD_S2DEG_H
    for i, a in enumerate(AXES):
        ax[i].fill_between(t, -s3[:, i], s3[:, i], color="r", alpha=0.15, label="±3σ (filter)")
        ax[i].plot(t, err[:, i], lw=0.8, label="truth - estimate")
        ax[i].axhline(0, color="k", lw=0.5)
        steady = np.abs(err[t >= settle, i])
        if steady.size and np.isfinite(steady).any():
            lim = max(4 * float(np.nanpercentile(steady, 99.5)),
                      1.2 * float(np.nanmax(s3[t >= settle, i])), 1e-9)
            ax[i].set_ylim(-lim, lim)
        ax[i].set_ylabel(f"{a}_B (deg/h)")
        ax[i].grid(alpha=0.3)
    ax[0].legend(loc="upper right", fontsize=8)
    ax[0].set_title(f"{run.scenario.name}: gyro-bias estimation error")
    ax[-1].set_xlabel("t (s)")
    files.append(_save(fig, out / "bias.png"))

    names = list(run.sensors)
    fig, ax = plt.subplots(figsize=(8, 1.2 + 0.6 * max(len(names), 1)))
    colors = {0: "lightgray", 1: "tab:green", 2: "tab:red", 3: "tab:orange"}
    labels = {0: "invalid / missing", 1: "accepted", 2: "gated out", 3: "filter reset"}
    for i, n in enumerate(names):
        d_ = run.sensors[n]
        for code, c in colors.items():
            sel = d_["status"] == code
            if sel.any():
                ax.scatter(d_["t_s"][sel], np.full(sel.sum(), i), s=4, c=c, marker="|",
                           label=labels[code])
    ax.set_yticks(range(len(names)), names)
    ax.set_ylim(-0.5, len(names) - 0.5)
    ax.set_xlabel("t (s)")
    ax.set_title("sensor validity and MEKF update outcome")
    h, lab = ax.get_legend_handles_labels()
    uniq = dict(zip(lab, h))
    if uniq:
        ax.legend(uniq.values(), uniq.keys(), loc="upper right", fontsize=7, markerscale=3)
    files.append(_save(fig, out / "sensors.png"))
    return files


