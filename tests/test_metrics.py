"""Evaluation metrics on hand-computed cases."""
import math

import numpy as np
import pytest

from vpr_voter.evaluation.metrics import (Z_LEVELS, correct_matches, exact_p_value, mcnemar, oracle_bound, pr_curve,
                                          recall_at_n)


def test_mcnemar_known_table():
    # A right / B wrong on 8 queries, A wrong / B right on 2, both agree on the rest.
    a = np.array([1] * 8 + [0] * 2 + [1] * 5 + [0] * 3, bool)
    b = np.array([0] * 8 + [1] * 2 + [1] * 5 + [0] * 3, bool)
    test = mcnemar(a, b)
    assert (test.a_only, test.b_only) == (8, 2)
    assert test.z == pytest.approx(6 / math.sqrt(10))  # 1.897
    assert test.p_value == pytest.approx(2 * (1 + 10 + 45) / 1024)  # exact binomial: 0.109375
    # 10 discordant pairs: the exact test decides, and p = 0.109 is significant at no level (Z alone says 90%)
    assert test.test == "exact" and test.significant == {"90%": False, "95%": False, "99%": False}
    assert mcnemar(b, a).z == pytest.approx(-test.z)
    assert mcnemar(a, a).z == 0.0 and mcnemar(a, a).p_value == 1.0


def discordant(nsf: int, nfs: int) -> tuple[np.ndarray, np.ndarray]:
    """Correct flags of A and B with `nsf` frames only A gets right and `nfs` only B, plus 3 both right."""
    a = np.array([1] * nsf + [0] * nfs + [1] * 3, bool)
    return a, np.array([0] * nsf + [1] * nfs + [1] * 3, bool)


def test_mcnemar_small_discordant_counts_are_decided_by_the_exact_test():
    # Corridor, K = 5, condorcet vs plurality: 5 vs 0. Z = 2.24 > 1.96, but the exact p is 2 / 2^5.
    test = mcnemar(*discordant(5, 0))
    assert test.z == pytest.approx(math.sqrt(5)) and test.p_value == pytest.approx(0.0625)
    assert test.test == "exact"
    assert test.significant == {"90%": True, "95%": False, "99%": False}


def test_mcnemar_from_25_discordant_pairs_on_is_decided_by_z():
    test = mcnemar(*discordant(17, 8))  # Z = 9 / 5 = 1.8; the exact p = 0.108 would say no
    assert test.test == "z" and test.z == pytest.approx(1.8) and test.p_value > 0.10
    assert test.significant == {"90%": True, "95%": False, "99%": False}
    assert mcnemar(*discordant(16, 8)).test == "exact"  # 24 pairs


def test_normal_quantiles_and_exact_p_values_match_their_tables():
    assert Z_LEVELS == pytest.approx({"90%": 1.6448536, "95%": 1.9599640, "99%": 2.5758293})  # two-sided z tables
    assert exact_p_value(30, 10) == pytest.approx(2 * sum(math.comb(40, i) for i in range(11)) / 2**40, rel=1e-12)
    assert exact_p_value(3, 40) == pytest.approx(2 * sum(math.comb(43, i) for i in range(4)) / 2**43, rel=1e-12)
    assert exact_p_value(7, 7) == exact_p_value(7, 6) == 1.0 and exact_p_value(0, 0) == 1.0


def test_exact_p_values_equal_scipys_binomial_test():
    from scipy.stats import binomtest

    for nsf in range(0, 30):
        for nfs in range(0, 30):
            expected = binomtest(nsf, nsf + nfs).pvalue if nsf + nfs else 1.0
            assert exact_p_value(nsf, nfs) == pytest.approx(expected, rel=1e-12, abs=1e-300), (nsf, nfs)


def test_known_pr_curve():
    confidence = np.array([0.9, 0.8, 0.8, 0.5, 0.1])
    correct = np.array([True, True, False, True, False])
    curve = pr_curve(confidence, correct)
    # thresholds 0.9, 0.8 (two frames at once), 0.5, 0.1
    assert curve.thresholds.tolist() == [0.9, 0.8, 0.5, 0.1]
    assert curve.precision.tolist() == pytest.approx([1.0, 2 / 3, 3 / 4, 3 / 5])
    assert curve.recall.tolist() == pytest.approx([0.2, 0.4, 0.6, 0.6])
    assert curve.auc == pytest.approx(0.2 * 1.0 + 0.2 * 2 / 3 + 0.2 * 3 / 4)
    assert curve.recall_at_full_precision == pytest.approx(0.2)


def test_pr_curve_first_decision_wrong_has_no_recall_at_full_precision():
    curve = pr_curve(np.array([0.9, 0.5]), np.array([False, True]))
    assert curve.recall_at_full_precision == 0.0 and curve.auc == pytest.approx(0.5 * 0.5)


def test_correct_recall_at_n_and_oracle():
    truth = [{1, 2}, {5}, {7}]
    assert correct_matches(np.array([2, 4, -1]), truth).tolist() == [True, False, False]
    rankings = np.array([[3, 1, -1], [4, 6, 5], [0, 8, 9]])
    assert recall_at_n(rankings, truth, (1, 2, 3)) == {1: 0.0, 2: pytest.approx(1 / 3), 3: pytest.approx(2 / 3)}
    assert oracle_bound(np.array([[1, 9], [9, 5], [0, 0]]), truth) == pytest.approx(2 / 3)
