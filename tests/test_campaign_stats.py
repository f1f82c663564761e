"""Campaign statistics against independent references: scipy.stats' own implementations
(``binomtest(...).proportion_ci``, ``spearmanr``, ``mstats.mquantiles``) and published closed
forms (Wilks' tolerance-limit sample sizes), on cases built here -- never the code's own output.

The summary and requirement figures are checked through :class:`CampaignResult` on synthetic
records, so the path a campaign takes (table -> statistics -> requirement checks -> ranking)
is the one under test, not only the helper functions.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import stats as ss

from attopt.campaign import load_campaign
from attopt.campaign import stats
from attopt.campaign.results import PERCENTILES, CampaignResult

NOMINAL = Path(__file__).resolve().parents[1] / "problems" / "campaign_single_axis_nominal.yaml"

CASES = [(37, 40, 0.9), (40, 40, 0.9), (0, 10, 0.95), (5, 100, 0.95), (997, 1000, 0.9),
         (1, 3, 0.8)]


@pytest.mark.parametrize("k,n,c", CASES)
def test_clopper_pearson_and_wilson_match_scipy_binomtest(k, n, c):
    """A one-sided bound at confidence c is the matching end of the two-sided interval at
    2c - 1 (both intervals are equal-tailed)."""
    ref = ss.binomtest(k, n)
    cp = ref.proportion_ci(confidence_level=2 * c - 1, method="exact")
    wi = ref.proportion_ci(confidence_level=2 * c - 1, method="wilson")
    lo, hi = stats.clopper_pearson(k, n, c)
    assert lo == pytest.approx(cp.low, abs=1e-10) and hi == pytest.approx(cp.high, abs=1e-10)
    lo, hi = stats.wilson(k, n, c)
    assert lo == pytest.approx(wi.low, abs=1e-12) and hi == pytest.approx(wi.high, abs=1e-12)


def test_clopper_pearson_zero_failures_closed_form():
    """n successes out of n: the exact lower bound is (1 - c)^(1/n) (the 852-run rule)."""
    for n, c in ((852, 0.9), (299, 0.95), (59, 0.95)):
        assert stats.clopper_pearson(n, n, c)[0] == pytest.approx((1 - c) ** (1 / n), rel=1e-12)
    assert stats.clopper_pearson(852, 852, 0.9)[0] >= 0.9973 > \
        stats.clopper_pearson(851, 851, 0.9)[0]


def test_percentile_bound_is_wilks_order_statistic():
    """Wilks (1941) one-sided tolerance limits, the 95 %/95 % sizes of nuclear-safety and GNC
    Monte Carlo practice: 59 runs make the maximum a bound, 93 runs the second largest, 124
    the third; one run fewer is not enough."""
    x = np.arange(1.0, 200.0)
    for n, rank_from_top in ((59, 1), (93, 2), (124, 3)):
        assert stats.percentile_upper_bound(x[:n], 95, 0.95) == x[n - rank_from_top]
        short = stats.percentile_upper_bound(x[:n - 1], 95, 0.95)
        assert short is None or short == x[n - 1 - (rank_from_top - 1)]
    assert stats.percentile_upper_bound(x[:58], 95, 0.95) is None
    # the mirrored lower bound of the 5th percentile is the minimum for 59 runs
    assert stats.percentile_lower_bound(x[:59], 5, 0.95) == x[0]


def test_spearman_matches_scipy_with_ties_and_nan():
    rng = np.random.default_rng(11)
    x = rng.normal(size=60)
    y = x ** 3 + 0.5 * rng.normal(size=60)
    y[5] = y[6]                                         # a tie
    x[:3] = np.round(x[:3])                             # ties in x
    y[10] = np.nan                                      # a failed run
    ok = np.isfinite(y)
    assert stats.spearman(x, y) == pytest.approx(ss.spearmanr(x[ok], y[ok]).statistic,
                                                 abs=1e-14)
    assert math.isnan(stats.spearman(np.ones(10), np.arange(10.0)))


def _result(tmp_path, values, params, requirements):
    """A CampaignResult of synthetic runs: figure ``f`` (NaN = failed run), parameters."""
    doc = {"name": "synthetic", "nominal": str(NOMINAL), "kind": "slew", "seed": 1, "runs": 1,
           "slew": {"mode": "eigenaxis"}, "requirements": requirements,
           "output": {"plots": False, "worst_runs": 3}}
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(doc))
    camp = load_campaign(p)
    recs = []
    for i, v in enumerate(values):
        ok = math.isfinite(v)
        recs.append({"run": i, "status": "ok" if ok else "failed",
                     "error_type": None if ok else "SolverFailed",
                     "detail": "" if ok else "SolverFailed: synthetic", "seed": 1,
                     "spawn_key": [i], "noise_seed": None, "wall_s": 0.0, "cpu_s": 0.0,
                     "params": {name: float(col[i]) for name, col in params.items()},
                     "figures": {"eigenaxis_time_s": v} if ok else {}})
    return CampaignResult(camp, recs)


def test_campaign_summary_against_scipy(tmp_path):
    """Lognormal figure, 300 runs, 4 failed; a parameter that drives it and one that doesn't."""
    rng = np.random.default_rng(7)
    n = 300
    a = rng.uniform(1.0, 2.0, n)
    noise = rng.normal(size=n)
    f = np.exp(0.3 * noise + 2.0 * a)
    f[[17, 50, 123, 299]] = np.nan
    res = _result(tmp_path, f, {"a": a, "noise": rng.normal(size=n)}, [
        {"figure": "eigenaxis_time_s", "max": 60.0, "percentile": 90, "confidence": 0.9},
        {"figure": "eigenaxis_time_s", "max": 60.0, "percentile": 90, "confidence": 0.9,
         "method": "wilson", "failed_runs": "exclude"},
        {"figure": "eigenaxis_time_s", "min": 5.0, "percentile": 95, "confidence": 0.95}])
    s = res.summary()
    good = f[np.isfinite(f)]
    st = s["figures"]["eigenaxis_time_s"]
    assert st["n"] == good.size == 296 and s["failed"] == 4
    assert st["mean"] == pytest.approx(ss.describe(good).mean, rel=1e-14)
    assert st["std"] == pytest.approx(math.sqrt(ss.describe(good).variance), rel=1e-12)
    # percentiles: linear interpolation between order statistics (Hyndman-Fan 7), as scipy's
    # mquantiles with alphap = betap = 1 computes it
    ref = ss.mstats.mquantiles(good, [p / 100 for p in PERCENTILES], alphap=1, betap=1)
    for p, r in zip(PERCENTILES, ref):
        assert st["percentiles"][f"{p:g}"] == pytest.approx(r, rel=1e-13)
    order = np.argsort(-np.where(np.isfinite(f), f, -np.inf))[:3]
    assert [w["run"] for w in st["worst"]] == list(order)
    # requirement checks: failed runs violate (n = 300) or are excluded (n = 296)
    r = res.requirement_checks()
    k = int(np.sum(good <= 60.0))
    ci = ss.binomtest(k, n).proportion_ci(confidence_level=0.8, method="exact")
    assert (r[0]["n"], r[0]["n_satisfied"]) == (n, k)
    assert r[0]["probability_lower_bound"] == pytest.approx(ci.low, abs=1e-10)
    assert r[0]["passed"] == (ci.low >= 0.9)
    ci = ss.binomtest(k, good.size).proportion_ci(confidence_level=0.8, method="wilson")
    assert (r[1]["n"], r[1]["n_satisfied"]) == (good.size, k)
    assert r[1]["probability_lower_bound"] == pytest.approx(ci.low, abs=1e-12)
    k3 = int(np.sum(good >= 5.0))
    ci = ss.binomtest(k3, n).proportion_ci(confidence_level=0.9, method="exact")
    assert r[2]["probability_lower_bound"] == pytest.approx(ci.low, abs=1e-10)
    # the order-statistic bound of the 90th percentile (failed runs at +inf): rank r is the
    # smallest with P(Bin(n, 0.9) <= r - 1) >= 0.9, i.e. r - 1 = binom.ppf(0.9, n, 0.9)
    rank = int(ss.binom.ppf(0.9, n, 0.9)) + 1
    assert r[0]["percentile_confidence_bound"] == np.sort(np.where(np.isfinite(f), f,
                                                                   np.inf))[rank - 1]
    # ranking: the driving parameter first, with scipy's rho
    sens = s["sensitivity_spearman"]["eigenaxis_time_s"]
    assert sens[0]["parameter"] == "a"
    ok = np.isfinite(f)
    assert sens[0]["spearman_rho"] == pytest.approx(ss.spearmanr(a[ok], f[ok]).statistic,
                                                    abs=1e-14)
    assert abs(sens[1]["spearman_rho"]) < 0.2
