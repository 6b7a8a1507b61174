"""pipeline.stats: the paired tests of the reproduction against hand-computed and enumerated ground truth."""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # until pyproject's package list includes pipeline*
    sys.path.insert(0, str(REPO))

from pipeline.stats import (  # noqa: E402
    bootstrap_paired_diff,
    mcnemar_exact,
    significant,
    vs_reference,
    wilcoxon_paired,
)


def test_mcnemar_exact_known_values():
    # b = 0 (reference-only successes), c = 6 (other-only): p = 2 * 0.5**6
    ref = [False] * 6 + [True] * 4
    other = [True] * 6 + [True] * 4
    res = mcnemar_exact(ref, other)
    assert (res["b"], res["c"], res["n"]) == (0, 6, 10)
    assert res["p"] == pytest.approx(2 * 0.5**6, rel=1e-12)
    # b = 1, c = 4: two-sided binomial = 2 * P(X <= 1 | 5, 0.5) = 2 * 6 / 32
    res = mcnemar_exact([True, False, False, False, False], [False, True, True, True, True])
    assert (res["b"], res["c"]) == (1, 4) and res["p"] == pytest.approx(12 / 32, rel=1e-12)
    # symmetric: swapping the two gives the same p
    assert mcnemar_exact([False, True, True, True, True], [True, False, False, False, False])["p"] == res["p"]


def test_mcnemar_without_discordant_pairs_is_p_one_and_says_so():
    res = mcnemar_exact([True, False, True], [True, False, True])
    assert res["p"] == 1.0 and (res["b"], res["c"]) == (0, 0) and "no discordant pair" in res["note"]
    assert mcnemar_exact([], [])["p"] == 1.0
    with pytest.raises(ValueError, match="one length"):
        mcnemar_exact([True], [True, False])


def _exact_wilcoxon_p(d: list[float]) -> float:
    """Two-sided p of the signed-rank statistic by enumerating every sign assignment (no ties, no zeros)."""
    ranks = np.argsort(np.argsort(np.abs(d))) + 1
    w_plus = ranks[np.asarray(d) > 0].sum()
    stat = min(w_plus, ranks.sum() - w_plus)
    signs_all = itertools.product((0, 1), repeat=len(d))
    sums = [sum(r for r, s in zip(ranks, signs, strict=True) if s) for signs in signs_all]
    return min(1.0, 2 * sum(s <= stat for s in sums) / len(sums))


def test_wilcoxon_matches_the_enumerated_exact_distribution():
    ref = np.zeros(6)
    other = np.array([1.0, -2.0, 3.0, 4.0, 5.0, 6.0])  # W- = 2: {}, {1}, {2} of 64 subsets -> 2 * 3 / 64
    res = wilcoxon_paired(ref, other)
    assert res["method"] == "exact" and res["n"] == res["n_nonzero"] == 6
    assert res["p"] == pytest.approx(6 / 64, rel=1e-12) == _exact_wilcoxon_p(list(other))
    assert res["median_diff"] == pytest.approx(3.5)
    d = [0.5, -1.5, 2.5, 3.25, -4.0, 6.0, 7.5]
    assert wilcoxon_paired(np.zeros(7), d)["p"] == pytest.approx(_exact_wilcoxon_p(d), rel=1e-12)
    # all positive: p = 2 / 2**5
    assert wilcoxon_paired([0] * 5, [1, 2, 3, 4, 5])["p"] == pytest.approx(2 / 32, rel=1e-12)


def test_wilcoxon_drops_missing_and_zero_pairs_and_handles_all_equal():
    # NaN / None pairs dropped, zero differences dropped: the same as the five nonzero pairs alone
    res = wilcoxon_paired([0, 0, float("nan"), 0, 0, 0, 0, None], [1, 2, 5, 0, 3, 4, 5, 1])
    assert (res["n"], res["n_nonzero"]) == (6, 5) and res["p"] == pytest.approx(2 / 32, rel=1e-12)
    same = wilcoxon_paired([0.0, 1.0, 2.0], [0.0, 1.0, 2.0])
    assert same["p"] == 1.0 and "zero" in same["note"] and same["method"] is None
    empty = wilcoxon_paired([float("nan")], [1.0])
    assert empty["p"] == 1.0 and "no pair" in empty["note"]
    tied = wilcoxon_paired([0, 0, 0, 0], [1, 1, -1, 1])  # tied |d|: the normal approximation, said so
    assert tied["method"] == "approx" and 0 < tied["p"] <= 1


def test_bootstrap_of_a_constant_difference_is_that_constant_with_zero_width():
    res = bootstrap_paired_diff([0.1, 0.2, 0.3, 0.4], [0.15, 0.25, 0.35, 0.45])
    assert res["diff"] == pytest.approx(0.05, abs=1e-15) and res["n"] == 4
    assert res["ci95"][0] == res["ci95"][1] == res["diff"]


def test_bootstrap_interval_is_seeded_and_brackets_the_mean():
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 1, 20)
    b = a + 0.1 + rng.normal(0, 0.05, 20)
    r1, r2 = bootstrap_paired_diff(a, b, seed=5), bootstrap_paired_diff(a, b, seed=5)
    assert r1 == r2
    d = b - a
    assert r1["diff"] == pytest.approx(d.mean())
    lo, hi = r1["ci95"]
    assert lo < d.mean() < hi and lo > 0  # a clear positive shift: the interval excludes 0
    # the percentile interval is close to the normal one (mean +- 1.96 s / sqrt(n)) for 20 pairs
    half = 1.96 * d.std(ddof=0) / math.sqrt(d.size)
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.15)
    one = bootstrap_paired_diff([1.0], [2.0])
    assert one["diff"] == 1.0 and all(math.isnan(v) for v in one["ci95"]) and "one pair" in one["note"]
    none = bootstrap_paired_diff([float("nan")], [2.0])
    assert math.isnan(none["diff"]) and none["n"] == 0 and "no pair" in none["note"]


def test_vs_reference_keys_and_significance():
    seqs = [{"methods": {"drm": {"FOR": 0.1, "FSR": 0.9, "OR": 0.8, "OR_other": 0.8, "OR_glass": float("nan")},
                         "naive": {"FOR": 0.3, "FSR": 0.7, "OR": 0.8, "OR_other": 0.8, "OR_glass": float("nan")}}}
            for _ in range(5)]
    trials = [{"methods": {"drm": {"success": True, "stops_per_10m": 0.0},
                           "naive": {"success": False, "stops_per_10m": float(k + 1)}}} for k in range(6)]
    vs = vs_reference(seqs, trials, "naive", "drm")
    assert vs["for_diff"] == pytest.approx(0.2) and vs["for_diff_ci95"] == [vs["for_diff"]] * 2
    assert vs["or_diff"] == 0.0 and significant(vs, "OR") is False and significant(vs, "FOR") is True
    assert vs["or_glass_diff_n"] == 0 and significant(vs, "OR_glass") is None
    assert (vs["success_b"], vs["success_c"]) == (6, 0) and vs["success_p"] == pytest.approx(2 * 0.5**6)
    assert significant(vs, "success") is True
    assert vs["stops_per_10m_p"] == pytest.approx(2 / 64) and vs["stops_per_10m_n"] == 6
    assert significant(vs, "stops_per_10m") is True
    assert vs_reference(seqs, [], "none", "drm").get("success_p") is None  # no trials: no closed-loop keys
