"""Plots of a Monte Carlo campaign (:class:`attopt.campaign.results.CampaignResult`).

``envelopes.png``    percentile envelopes (50 %, 90 %, 99 %, max) of each recorded time history
                     across the runs (a finished slew holds its last value)
``figures.png``      histogram and empirical CDF of each summary figure, requirement bounds marked
``sensitivity.png``  each figure against the drawn parameters of largest |Spearman rho|
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


from attopt.campaign.engine import RunStatus
from attopt.plots._common import pyplot as _plt

__all__ = ["plot_campaign", "envelope"]


def envelope(histories: list, name: str, points: int = 300, percentiles=(50, 90, 99, 100)):
    """Common time grid (s) and the percentiles (rows, in ``percentiles`` order) of history
    ``name`` across ``histories`` (dicts with ``t_s``), each held at its last value after its
    end."""
    ends = [h["t_s"][-1] for h in histories if name in h]
    starts = [h["t_s"][0] for h in histories if name in h]
    if not ends:
        return None, None
    grid = np.linspace(min(starts), max(ends), points)
    Y = np.array([np.interp(grid, h["t_s"], h[name]) for h in histories if name in h])
    return grid, np.percentile(Y, percentiles, axis=0)


def _envelopes(result, path: Path):
    store = result.store
    hists = [h for h in (store.histories(r["run"]) for r in result.records
                         if RunStatus(r["status"]) is RunStatus.OK) if h]
    if not hists:
        return None
    names = [k for k in hists[0] if k != "t_s"]
    plt = _plt()
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.8 * len(names)), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        grid, P = envelope(hists, name)
        ax.fill_between(grid, P[0], P[3], color="tab:blue", alpha=0.15, label="max")
        ax.fill_between(grid, P[0], P[2], color="tab:blue", alpha=0.25, label="99 %")
        ax.fill_between(grid, P[0], P[1], color="tab:blue", alpha=0.4, label="90 %")
        ax.plot(grid, P[0], color="k", lw=1, label="median")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        if np.all(P > 0) and P[3].max() / max(P[0].min(), 1e-300) > 1e3:
            ax.set_yscale("log")
    axes[0, 0].legend(loc="upper right", fontsize=7)
    axes[0, 0].set_title(f"{result.campaign.name}: percentile envelopes over "
                         f"{len(hists)} runs")
    axes[-1, 0].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _plotted_figures(result):
    from attopt.campaign.results import TIMING_COLUMNS
    return [f for f in result.figure_names if f not in TIMING_COLUMNS]


def _figures(result, path: Path):
    df = result.table()
    names = [f for f in _plotted_figures(result) if np.isfinite(df[f]).any()]
    if not names:
        return None
    plt = _plt()
    fig, axes = plt.subplots(len(names), 2, figsize=(9, 2.4 * len(names)), squeeze=False)
    for (ah, ac), f in zip(axes, names):
        x = df[f].to_numpy(float)
        x = x[np.isfinite(x)]
        ah.hist(x, bins=min(50, max(5, int(np.sqrt(x.size)))), color="tab:blue", alpha=0.8)
        xs = np.sort(x)
        ac.step(xs, np.arange(1, xs.size + 1) / xs.size, where="post")
        for q in result.campaign.requirements:
            if q.figure == f:
                b = q.max if q.max is not None else q.min
                for a in (ah, ac):
                    a.axvline(b, color="r", ls="--", lw=1)
                ac.axhline(q.percentile / 100, color="r", ls=":", lw=0.8)
        ah.set_ylabel("runs")
        ac.set_ylabel("CDF")
        ah.set_xlabel(f)
        ac.set_xlabel(f)
        ah.grid(alpha=0.3)
        ac.grid(alpha=0.3)
    axes[0, 0].set_title(f"{result.campaign.name}: {len(df)} runs, {result.n_failed} failed")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _sensitivity(result, path: Path, top: int = 3):
    df = result.table()
    sens = result.sensitivity(top)
    req = [q.figure for q in result.campaign.requirements]
    names = [f for f in _plotted_figures(result) if sens.get(f)]
    names = sorted(names, key=lambda f: f not in req)[:6]
    if not names:
        return None
    plt = _plt()
    fig, axes = plt.subplots(len(names), top, figsize=(3.2 * top, 2.6 * len(names)),
                             squeeze=False)
    for row, f in zip(axes, names):
        for ax, s in zip(row, sens[f] + [None] * top):
            if s is None:
                ax.axis("off")
                continue
            ax.scatter(df[f"draw.{s['parameter']}"], df[f], s=6, alpha=0.6)
            ax.set_xlabel(s["parameter"], fontsize=7)
            ax.set_ylabel(f, fontsize=7)
            ax.set_title(f"Spearman rho {s['spearman_rho']:+.2f}", fontsize=8)
            ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_campaign(result, out_dir) -> list:
    """Write the campaign plots into ``out_dir`` (created); returns the files written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = [_envelopes(result, out / "envelopes.png") if result.store is not None else None,
             _figures(result, out / "figures.png"), _sensitivity(result, out / "sensitivity.png")]
    return [f for f in files if f is not None]
