"""The results of a campaign: the table (one row per run), statistics per figure, requirement
checks with confidence bounds, rank-correlation sensitivity, and their files.

Table columns: ``run``, ``status`` (``ok``/``failed``), ``error_type``, ``detail`` (the error),
``seed``, ``noise_seed``, ``wall_s`` and ``cpu_s`` (wall-clock and CPU time of the run: the only
columns that differ between repeats),
one ``draw.<path>[...]`` column per drawn parameter, then one column per figure (NaN for failed
runs).

Requirement check (``figure <= max`` at ``percentile`` % with ``confidence``): ``k`` runs of ``n``
satisfy it (failed runs count as violations unless ``failed_runs: exclude``); it passes when the
one-sided lower confidence bound of the success probability (Clopper-Pearson, or Wilson) is at
least ``percentile / 100``. Reported with it: the sample percentile of the figure, its
distribution-free upper confidence bound (order statistic) and the number of runs a zero-failure
demonstration would need.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from attopt.campaign import stats
from attopt.campaign.engine import RunStatus
from attopt.campaign.runners import FIGURE_UNITS
from attopt.io import atomic_file, write_json

__all__ = ["CampaignResult", "PERCENTILES", "TIMING_COLUMNS"]

PERCENTILES = (50.0, 90.0, 99.0, 99.73)
TIMING_COLUMNS = ("wall_s", "cpu_s", "solver_wall_s")
"""Wall-clock columns (differ between repetitions; every other column is bit-identical)."""

_BASE = ("run", "status", "error_type", "detail", "seed", "noise_seed", "wall_s", "cpu_s")


def _pct_key(p: float) -> str:
    return f"{p:g}"


@dataclass
class CampaignResult:
    """All runs of a campaign (see the module docstring); ``save(dir)`` writes the table,
    ``summary.json`` and the plots."""

    campaign: object
    records: list
    store: object = None
    _table: object = field(default=None, repr=False)

    @classmethod
    def collect(cls, campaign, store, n: int) -> "CampaignResult":
        """Read runs ``0..n-1`` from ``store`` (those present)."""
        recs = [store.read(i) for i in sorted(store.done(n))]
        return cls(campaign, recs, store)

    # ---- the table ----------------------------------------------------------------------------
    def _names(self, part: str) -> list:
        """The keys of ``part`` ("figures" or "params") over all runs, in first-seen order."""
        return list(dict.fromkeys(k for r in self.records for k in r[part]))

    @property
    def figure_names(self) -> list:
        """Summary figures of the runs (columns of the table), in first-seen order."""
        return self._names("figures")

    @property
    def param_names(self) -> list:
        """Drawn parameters (dotted paths of the nominal file), in first-seen order."""
        return self._names("params")

    def table(self):
        """The pandas DataFrame of the runs (sorted by run index)."""
        if self._table is None:
            import pandas as pd
            figs, params = self.figure_names, self.param_names
            rows = []
            for r in self.records:
                row = {"run": r["run"], "status": r["status"], "error_type": r["error_type"],
                       "detail": r["detail"], "seed": r["seed"], "noise_seed": r["noise_seed"],
                       "wall_s": r["wall_s"], "cpu_s": r.get("cpu_s")}
                for p in params:
                    row[f"draw.{p}"] = r["params"].get(p, math.nan)
                for f in figs:
                    row[f] = r["figures"].get(f, math.nan)
                rows.append(row)
            cols = list(_BASE) + [f"draw.{p}" for p in params] + figs
            df = pd.DataFrame(rows, columns=cols)
            for c in cols[len(_BASE):]:
                df[c] = df[c].astype(float)
            df["noise_seed"] = df["noise_seed"].astype("Int64")
            df["wall_s"] = df["wall_s"].astype(float)
            df["cpu_s"] = df["cpu_s"].astype(float)
            self._table = df.sort_values("run").reset_index(drop=True)
        return self._table

    @property
    def n_runs(self) -> int:
        return len(self.records)

    @property
    def n_failed(self) -> int:
        return sum(1 for r in self.records if RunStatus(r["status"]) is not RunStatus.OK)

    # ---- statistics ---------------------------------------------------------------------------
    def _worst_direction(self, figure: str) -> str:
        for q in self.campaign.requirements:
            if q.figure == figure:
                return "max" if q.max is not None else "min"
        return "max"

    def statistics(self) -> dict:
        """Per figure: n, mean, std (ddof 1), min, max, percentiles, worst runs."""
        df = self.table()
        out = {}
        k = self.campaign.output.worst_runs
        for f in self.figure_names:
            v = df[f].to_numpy(float)
            ok = np.isfinite(v)
            x = v[ok]
            runs = df["run"].to_numpy()[ok]
            if x.size == 0:
                out[f] = {"unit": FIGURE_UNITS(f), "n": 0}
                continue
            direction = self._worst_direction(f)
            order = np.argsort(-x if direction == "max" else x, kind="stable")[:k]
            out[f] = {"unit": FIGURE_UNITS(f), "n": int(x.size), "mean": float(x.mean()),
                      "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
                      "min": float(x.min()), "max": float(x.max()),
                      "percentiles": {_pct_key(p): float(np.percentile(x, p))
                                      for p in PERCENTILES},
                      "worst_is": direction,
                      "worst": [{"run": int(runs[j]), "value": float(x[j])} for j in order]}
        return out

    def requirement_checks(self) -> list:
        """One dict per requirement of the campaign file (see the module docstring)."""
        df = self.table()
        out = []
        for q in self.campaign.requirements:
            name = q.name or f"{q.figure} {'<=' if q.max is not None else '>='} " \
                             f"{q.max if q.max is not None else q.min:g}"
            p = q.percentile / 100.0
            if q.figure not in df.columns or q.figure.startswith("draw.") \
                    or q.figure in _BASE:   # bookkeeping columns (status, detail, ...) are not figures
                out.append({"name": name, "figure": q.figure, "passed": False,
                            "detail": f"no figure '{q.figure}' in the results (figures: "
                                      f"{', '.join(self.figure_names) or 'none'})"})
                continue
            v = df[q.figure].to_numpy(float)
            finite = np.isfinite(v)
            sat = (v <= q.max) if q.max is not None else (v >= q.min)
            sat &= finite
            n = int(finite.sum()) if q.failed_runs == "exclude" else int(v.size)
            k = int(sat.sum())
            bounds = (stats.clopper_pearson if q.method == "clopper_pearson"
                      else stats.wilson)(k, n, q.confidence)
            lower = bounds[0]
            worst = np.inf if q.max is not None else -np.inf
            x = v[finite] if q.failed_runs == "exclude" else np.where(finite, v, worst)
            if q.max is not None:
                pct = _finite(np.percentile(x, q.percentile, method="higher")) if x.size \
                    else None
                pct_bound = stats.percentile_upper_bound(x, q.percentile, q.confidence)
            else:
                pct = _finite(np.percentile(x, 100 - q.percentile, method="lower")) if x.size \
                    else None
                pct_bound = stats.percentile_lower_bound(x, 100 - q.percentile, q.confidence)
            pct_bound = _finite(pct_bound)
            passed = bool(n > 0 and lower >= p)
            need = stats.runs_needed(p, q.confidence)
            detail = (f"{k}/{n} runs satisfy it; {q.method.replace('_', '-')} lower bound "
                      f"{lower:.5f} at {q.confidence:g} confidence "
                      f"{'>=' if passed else '<'} {p:g}")
            if not passed and k == n:
                detail += f" (a zero-failure demonstration needs {need} runs)"
            out.append({"name": name, "figure": q.figure, "unit": FIGURE_UNITS(q.figure),
                        "bound": {"max": q.max} if q.max is not None else {"min": q.min},
                        "percentile": q.percentile, "confidence": q.confidence,
                        "method": q.method, "failed_runs": q.failed_runs, "n": n,
                        "n_satisfied": k, "fraction_satisfied": k / n if n else None,
                        "probability_lower_bound": lower, "probability_upper_bound": bounds[1],
                        "sample_percentile": pct, "percentile_confidence_bound": pct_bound,
                        "runs_needed_zero_failures": need, "passed": passed,
                        "detail": detail})
        return out

    def sensitivity(self, top: int = 3) -> dict:
        """Per figure, the drawn parameters of largest |Spearman rank correlation|. A parameter
        column equal to an earlier one (``Jzz`` and ``moment[2]`` of a diagonal inertia) is
        listed once; a figure that varies by less than 1e-9 of its magnitude across the runs
        (numerical noise, e.g. a verified end-condition error) gets no ranking."""
        df = self.table()
        out = {}
        params, seen = [], []
        for p in (f"draw.{p}" for p in self.param_names):
            v = df[p].to_numpy(float)
            if not any(np.array_equal(v, w, equal_nan=True) for w in seen):
                params.append(p)
                seen.append(v)
        for f in self.figure_names:
            y = df[f].to_numpy(float)
            y = y[np.isfinite(y)]
            if y.size < 3 or np.ptp(y) <= 1e-9 * max(np.max(np.abs(y)), 1e-300):
                out[f] = []
                continue
            rows = []
            for p in params:
                rho = stats.spearman(df[p], df[f])
                if math.isfinite(rho):
                    rows.append({"parameter": p.removeprefix("draw."), "spearman_rho": rho})
            rows.sort(key=lambda r: -abs(r["spearman_rho"]))
            out[f] = rows[:top]
        return out

    @property
    def passed(self) -> bool:
        """Every requirement passed (True when there are none)."""
        return all(c["passed"] for c in self.requirement_checks())

    def summary(self) -> dict:
        """The ``summary.json`` content."""
        c = self.campaign
        fails = [{"run": r["run"], "seed": r["seed"], "spawn_key": r["spawn_key"],
                  "error_type": r["error_type"], "detail": r["detail"]}
                 for r in self.records if RunStatus(r["status"]) is not RunStatus.OK]
        return {"campaign": c.name, "description": c.description, "source": c.source,
                "nominal": c.nominal_source, "kind": c.kind,
                "mode": c.slew_mode if c.kind == "slew" else None, "seed": c.seed,
                "fingerprint": c.fingerprint,
                "runs": self.n_runs, "completed": self.n_runs - self.n_failed,
                "failed": self.n_failed, "failures": fails[:100],
                "dispersions": [d.path for d in c.dispersions],
                "figures": self.statistics(), "requirements": self.requirement_checks(),
                "all_requirements_passed": self.passed,
                "sensitivity_spearman": self.sensitivity(),
                "reproduce": "attopt campaign FILE --run I --out DIR re-creates run I alone"}

    # ---- files ------------------------------------------------------------------------------
    def save(self, out_dir, *, plots: bool | None = None) -> dict:
        """Write ``results.parquet``, ``results.csv``, ``summary.json`` (and ``plots/``) into
        ``out_dir``, each file atomically; returns the summary."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        df = self.table()
        _replace(out / "results.csv", lambda p: df.to_csv(p, index=False,
                                                          float_format="%.17g"))
        try:
            _replace(out / "results.parquet", lambda p: df.to_parquet(p, index=False))
        except ImportError:  # pragma: no cover - pyarrow is in the campaign extras
            pass
        s = self.summary()
        _replace(out / "summary.json", lambda p: write_json(p, s))
        if plots if plots is not None else self.campaign.output.plots:
            from attopt.plots.campaign import plot_campaign
            plot_campaign(self, out / "plots")
        return s


def _finite(x):
    return None if x is None or not math.isfinite(float(x)) else float(x)


def _replace(path: Path, write):
    with atomic_file(path) as tmp:
        write(tmp)
