"""Paired statistics of the reproduction: every method is run on the same sequences and driven through the same
scenarios as DRM+RGF, so its differences from DRM+RGF are tested pair by pair (issue 43).

- success (closed loop): the exact McNemar test, a two-sided binomial test (p = 0.5) on the discordant pairs:
  b = trials DRM+RGF succeeded and the other method failed, c = the reverse (``mcnemar_exact``);
- stops per 10 m: the paired Wilcoxon signed-rank test over the trials both methods drove some distance in
  (``wilcoxon_paired``; exact distribution without ties or zero differences, else the normal approximation,
  the method used recorded);
- map-level figures (FOR, FSR, OR, OR_other, OR_glass) across sequences: the mean paired difference and a seeded
  percentile bootstrap 95 % interval of it (``bootstrap_paired_diff``); a difference is significant at 0.05 when
  its interval excludes 0.

Every function takes plain arrays (NaN / None = no value, the pair dropped) and returns a JSON-ready dict. A case
without information (no discordant pair, every difference zero, no pair at all) gives p = 1 (no interval) with a
``note`` saying why, never NaN or an exception. ``vs_reference`` puts them together for one method against the
reference rows, under the key names results.json uses (``<level>.<method>.vs_drm.*``, see ``VS_KEYS``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np

from glaresim.errors import ConfigError

__all__ = ["ALPHA", "BOOTSTRAP_RESAMPLES", "MAP_DIFF_METRICS", "MIN_BOOTSTRAP_PAIRS", "VS_KEYS",
           "bootstrap_paired_diff", "mcnemar_exact", "significant", "vs_reference", "wilcoxon_paired"]

ALPHA = 0.05
"""Significance level of the results' README table."""

MIN_BOOTSTRAP_PAIRS = 5
"""Fewer paired sequences than this and a bootstrap interval says nothing (with 2 pairs it is their range, and two
differences of one sign would read as significant): ``significant`` gives None."""

BOOTSTRAP_RESAMPLES = 10000
"""Bootstrap resamples of a paired difference (the interval's ends move by ~0.1 of its half-width between seeds)."""

MAP_DIFF_METRICS = ("FOR", "FSR", "OR", "OR_other", "OR_glass")
"""Map-level figures whose paired differences across sequences are bootstrapped (results.json: ``<name>_diff``
with the metric in lower case, e.g. ``for_diff``, ``or_other_diff``)."""

VS_KEYS = {
    "success_p": "exact McNemar p of success (two-sided binomial test on the discordant pairs)",
    "success_b": "trials DRM+RGF succeeded in and this method failed",
    "success_c": "trials this method succeeded in and DRM+RGF failed",
    "success_n": "paired trials",
    "stops_per_10m_p": "paired Wilcoxon signed-rank p of stops per 10 m",
    "stops_per_10m_n": "pairs with a figure for both (both drove some distance)",
    "stops_per_10m_median_diff": "median of (this method - DRM+RGF) stops per 10 m",
    "<metric>_diff": "mean over sequences of (this method - DRM+RGF), metric in lower case (for, fsr, or, ...)",
    "<metric>_diff_ci95": "seeded paired bootstrap 95 % percentile interval of that mean",
    "<metric>_diff_n": "paired sequences",
    "<test>_note": "why a test has no information (p = 1, no interval), where it has none",
}
"""The keys of ``<level>.<method>.vs_drm`` in results.json and what each holds."""


def _check_paired(a: Sequence, b: Sequence) -> None:
    if len(a) != len(b):
        msg = f"paired samples must have one length, got {len(a)} and {len(b)}"
        raise ValueError(msg)


def _pairs(a: Sequence, b: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) as float arrays without the pairs where either is None / NaN / inf."""
    _check_paired(a, b)
    x = np.array([np.nan if v is None else float(v) for v in a], dtype=np.float64)
    y = np.array([np.nan if v is None else float(v) for v in b], dtype=np.float64)
    keep = np.isfinite(x) & np.isfinite(y)
    return x[keep], y[keep]


def mcnemar_exact(reference: Sequence[bool], other: Sequence[bool]) -> dict:
    """Exact McNemar test of paired successes: {'p', 'b', 'c', 'n', 'note'?}.

    b = pairs where ``reference`` succeeded and ``other`` failed, c = the reverse; p = the two-sided binomial test
    of b in b + c trials at 0.5 (``scipy.stats.binomtest``). b = 0, c = 6 gives p = 2 * 0.5**6 = 0.03125. Without a
    discordant pair p = 1 and ``note`` says so.
    """
    from scipy.stats import binomtest

    _check_paired(reference, other)
    r = np.asarray(reference, dtype=bool)
    o = np.asarray(other, dtype=bool)
    b, c = int(np.sum(r & ~o)), int(np.sum(~r & o))
    out: dict = {"b": b, "c": c, "n": int(r.size)}
    if b + c == 0:
        out["p"] = 1.0
        out["note"] = "no discordant pair: the two succeed and fail in the same trials"
        return out
    out["p"] = float(min(1.0, binomtest(b, b + c, 0.5, alternative="two-sided").pvalue))
    return out


def wilcoxon_paired(reference: Sequence[float], other: Sequence[float]) -> dict:
    """Paired Wilcoxon signed-rank test of ``other - reference``: {'p', 'n', 'n_nonzero', 'median_diff', 'method',
    'note'?}.

    Pairs with a missing value are dropped; zero differences are dropped (Wilcoxon's treatment). With no pair left,
    or every difference zero, p = 1 and ``note`` says why. ``method`` is 'exact' (scipy's exact null distribution:
    no ties among |d| and n <= 50) or 'approx' (the normal approximation, e.g. with tied |d|).
    """
    from scipy.stats import wilcoxon

    x, y = _pairs(reference, other)
    d = y - x
    nonzero = d[d != 0]
    out: dict = {"n": int(d.size), "n_nonzero": int(nonzero.size),
                 "median_diff": float(np.median(d)) if d.size else float("nan")}
    if d.size == 0:
        return out | {"p": 1.0, "method": None, "note": "no pair with a figure for both"}
    if nonzero.size == 0:
        return out | {"p": 1.0, "method": None, "note": "every paired difference is zero"}
    ties = np.unique(np.abs(nonzero)).size < nonzero.size
    method = "exact" if not ties and nonzero.size <= 50 else "approx"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy warns that the sample is small for the normal approximation
        res = wilcoxon(nonzero, zero_method="wilcox", alternative="two-sided", method=method)
    return out | {"p": float(min(1.0, res.pvalue)), "method": method}


def bootstrap_paired_diff(reference: Sequence[float], other: Sequence[float], resamples: int = BOOTSTRAP_RESAMPLES,
                          seed: int = 0) -> dict:
    """Mean paired difference ``other - reference`` and its percentile bootstrap 95 % interval: {'diff', 'ci95',
    'n', 'note'?}.

    The pairs (sequences) are resampled with replacement ``resamples`` times with ``numpy.random.default_rng(seed)``
    (same inputs and seed, same interval). A constant difference gives that constant with a zero-width interval.
    With no pair the difference is NaN; with one pair the interval is undefined ([NaN, NaN]); ``note`` says so.
    """
    if resamples < 1:
        msg = f"resamples must be >= 1, got {resamples}"
        raise ConfigError(msg, key="resamples")
    x, y = _pairs(reference, other)
    d = y - x
    nan = float("nan")
    if d.size == 0:
        return {"diff": nan, "ci95": [nan, nan], "n": 0, "note": "no pair with a figure for both"}
    mean = float(d.mean())
    if d.size == 1:
        return {"diff": mean, "ci95": [nan, nan], "n": 1, "note": "one pair: no interval"}
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, d.size, size=(resamples, d.size))
    means = d[idx].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    # a constant difference: every resample's mean is that constant (up to the last bit of the sum)
    lo, hi = (mean, mean) if np.ptp(d) == 0 else (float(lo), float(hi))
    return {"diff": mean, "ci95": [lo, hi], "n": int(d.size)}


def significant(entry: dict, test: str, alpha: float = ALPHA) -> bool | None:
    """Whether ``entry`` (a ``vs_drm`` dict) shows a difference at ``alpha`` for ``test``: 'success' or
    'stops_per_10m' (p < alpha), or a map metric's ``<metric>_diff`` (its interval excludes 0); None when the entry
    has no such figure, an undefined one, or a bootstrap over fewer than MIN_BOOTSTRAP_PAIRS sequences."""
    if test in ("success", "stops_per_10m"):
        p = entry.get(f"{test}_p")
        return None if p is None or not math.isfinite(p) else bool(p < alpha)
    ci = entry.get(f"{test.lower()}_diff_ci95")
    if entry.get(f"{test.lower()}_diff_n", 0) < MIN_BOOTSTRAP_PAIRS:
        return None
    if not ci or ci[0] is None or ci[1] is None or not (math.isfinite(ci[0]) and math.isfinite(ci[1])):
        return None
    return bool(ci[0] > 0 or ci[1] < 0)


def vs_reference(seqs: list[dict], trials: list[dict], method: str, reference: str, seed: int = 0) -> dict:
    """The ``vs_drm`` entry of ``method`` against ``reference``: paired over ``seqs`` (per-sequence results,
    ``{'methods': {name: {metric: value}}}``) for the map figures and over ``trials`` (per-scenario results,
    ``{'methods': {name: {'success', 'stops_per_10m'}}}``) for the closed loop; only the parts where both ran.
    Keys: ``VS_KEYS``."""
    out: dict = {}
    pairs = [s["methods"] for s in seqs if method in s.get("methods", {}) and reference in s.get("methods", {})]
    if pairs:
        for k, metric in enumerate(MAP_DIFF_METRICS):
            res = bootstrap_paired_diff([p[reference].get(metric) for p in pairs],
                                        [p[method].get(metric) for p in pairs], seed=seed + k)
            name = metric.lower()
            out[f"{name}_diff"], out[f"{name}_diff_ci95"], out[f"{name}_diff_n"] = res["diff"], res["ci95"], res["n"]
            if "note" in res:
                out[f"{name}_diff_note"] = res["note"]
    runs = [t["methods"] for t in trials if method in t.get("methods", {}) and reference in t.get("methods", {})]
    if runs:
        mc = mcnemar_exact([bool(r[reference]["success"]) for r in runs], [bool(r[method]["success"]) for r in runs])
        out |= {"success_p": mc["p"], "success_b": mc["b"], "success_c": mc["c"], "success_n": mc["n"]}
        if "note" in mc:
            out["success_note"] = mc["note"]
        wx = wilcoxon_paired([r[reference].get("stops_per_10m") for r in runs],
                             [r[method].get("stops_per_10m") for r in runs])
        out |= {"stops_per_10m_p": wx["p"], "stops_per_10m_n": wx["n"],
                "stops_per_10m_median_diff": wx["median_diff"], "stops_per_10m_method": wx["method"]}
        if "note" in wx:
            out["stops_per_10m_note"] = wx["note"]
    return out
