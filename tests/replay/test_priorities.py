"""Hand-computed Eq. (27)/(28) priorities and IS weights."""

import math

import numpy as np
import pytest

from hiril.replay.priorities import (
    MAX_RD_EXPONENT,
    RD_SCALE,
    importance_weights,
    sampling_probabilities,
    td_priority,
    tdrd_priority,
)


def test_td_priority_eq27():
    np.testing.assert_allclose(td_priority(np.array([-2.0, 0.0, 0.5]), eps=1e-3), [2.001, 0.001, 0.501])


def test_tdrd_priority_eq28_adds_exp_risk_difference_only_for_human_samples():
    td = np.array([0.5, -1.0, 0.2, 0.0])
    delta = np.array([False, True, True, False])
    du_rl = np.array([3.0, 2.0, 0.5, 9.0])
    du_h = np.array([0.0, 0.5, 1.5, 0.0])  # row 0/3: RL rows, du_h ignored
    k = tdrd_priority(td, delta, du_rl, du_h, eps=1e-3, rd_scale=None)  # Eq. (28) as printed
    expected = [0.501, 1.001 + math.exp(1.5), 0.201 + math.exp(-1.0), 0.001]
    np.testing.assert_allclose(k, expected, rtol=1e-12)


def test_tdrd_default_risk_difference_is_scale_free_and_bounded():
    td = np.array([0.5, -1.0, 0.2, 0.0])
    delta = np.array([False, True, True, False])
    du_rl = np.array([3.0, 2.0, 0.5, 9.0])
    du_h = np.array([0.0, 0.5, 1.5, 0.0])
    k = tdrd_priority(td, delta, du_rl, du_h, eps=1e-3)  # kappa = RD_SCALE
    expected = [0.501, 1.001 + math.exp(RD_SCALE * 1.5 / 2.5), 0.201 + math.exp(RD_SCALE * -1.0 / 2.0), 0.001]
    np.testing.assert_allclose(k, expected, rtol=1e-12)
    # The same risks in other return units give the same priority boost ...
    k100 = tdrd_priority(td, delta, 100 * du_rl, 100 * du_h, eps=1e-3)
    np.testing.assert_allclose(k100 - np.abs(td), k - np.abs(td), rtol=1e-12)
    # ... and no difference, however large, gives more than exp(kappa) (S0: printed Eq. 28 gave 1.7e17).
    big = tdrd_priority(np.zeros(2), np.array([True, True]), np.array([40.0, 0.0]), np.array([0.0, 0.0]), 1e-3)
    assert big[0] == pytest.approx(1e-3 + math.exp(RD_SCALE)) and big[1] == pytest.approx(1e-3 + 1.0)
    with pytest.raises(ValueError, match="rd_scale"):
        tdrd_priority(td, delta, du_rl, du_h, 1e-3, rd_scale=0.0)


def test_tdrd_without_risk_difference_is_eq27():
    td = np.array([0.5, -1.0])
    k = tdrd_priority(td, np.array([True, True]), np.array([5.0, 5.0]), np.array([0.0, 0.0]), 1e-3,
                      risk_difference=False)
    np.testing.assert_allclose(k, td_priority(td, 1e-3))


def test_tdrd_exponent_is_clipped_not_inf():
    k = tdrd_priority(np.array([0.0]), np.array([True]), np.array([1e6]), np.array([0.0]), 1e-3, rd_scale=None)
    assert np.isfinite(k).all() and k[0] == pytest.approx(1e-3 + math.exp(MAX_RD_EXPONENT))


def test_priority_bad_input():
    with pytest.raises(ValueError, match="eps must be > 0"):
        td_priority(np.array([1.0]), 0.0)
    with pytest.raises(ValueError, match="NaN/inf"):
        td_priority(np.array([np.nan]), 1e-3)
    with pytest.raises(ValueError, match="shape mismatch"):
        tdrd_priority(np.zeros(2), np.zeros(3, bool), np.zeros(2), np.zeros(2), 1e-3)


def test_sampling_probabilities_eq26_with_alpha():
    np.testing.assert_allclose(sampling_probabilities(np.array([1.0, 3.0]), alpha=1.0), [0.25, 0.75])
    np.testing.assert_allclose(sampling_probabilities(np.array([1.0, 4.0]), alpha=0.5), [1 / 3, 2 / 3])


def test_importance_weights_formula():
    # n = 4 stored, P = [0.1, 0.2, 0.3, 0.4]; w_i = (n P_i)^-beta / (n P_min)^-beta.
    p = np.array([0.1, 0.2, 0.4])
    w = importance_weights(p, n=4, beta=1.0, min_prob=0.1)
    np.testing.assert_allclose(w, [1.0, 0.5, 0.25])
    w = importance_weights(p, n=4, beta=0.5, min_prob=0.1)
    np.testing.assert_allclose(w, [1.0, 0.5**0.5, 0.25**0.5])
    assert importance_weights(p, n=4, beta=0.0, min_prob=0.1).tolist() == [1.0, 1.0, 1.0]
