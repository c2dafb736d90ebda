"""Replay storage, prioritized sampling frequencies and IS weights."""

import io

import numpy as np
import pytest
import torch

from hiril.replay import PrioritizedSampler, ReplayBuffer, ReplayConfig, Transition, sampling_probabilities


def _batch(n, obs_dim=3, act_dim=2, start=0, human_every=0):
    i = np.arange(start, start + n, dtype=np.float32)
    delta = (np.arange(n) % human_every == 0) if human_every else np.zeros(n, bool)
    return Transition(
        obs=np.repeat(i[:, None], obs_dim, 1),
        action=np.repeat(i[:, None], act_dim, 1) / 100,
        reward=i,
        next_obs=np.repeat(i[:, None] + 1, obs_dim, 1),
        terminated=np.arange(n) % 3 == 0,
        truncated=np.arange(n) % 3 == 1,
        delta=delta,
        a_rl=np.zeros((n, act_dim), np.float32),
        a_h=np.where(delta[:, None], 0.5, 0.0).astype(np.float32) * np.ones((n, act_dim), np.float32),
        du_rl=i * 0.1,
        du_h=np.where(delta, 0.01, 0.0),
    )


def test_add_single_and_batch_and_ring_overwrite():
    buf = ReplayBuffer((3,), 2, ReplayConfig(capacity=5))
    single = Transition(*(np.asarray(v)[0] for v in _batch(1)))
    assert buf.add(single).tolist() == [0]
    assert buf.add(_batch(3, start=1)).tolist() == [1, 2, 3]
    assert buf.add(_batch(3, start=4)).tolist() == [4, 0, 1]  # wraps: 5 and 6 overwrite slots 0, 1
    assert len(buf) == 5 and buf.n_added == 7 and buf.pos == 2
    np.testing.assert_array_equal(buf.get(np.arange(5)).reward, [5, 6, 2, 3, 4])


def test_terminated_and_truncated_are_stored_apart():
    buf = ReplayBuffer((3,), 2, ReplayConfig(capacity=8))
    buf.add(_batch(6))
    t = buf.get(np.arange(6))
    np.testing.assert_array_equal(t.terminated, [1, 0, 0, 1, 0, 0])
    np.testing.assert_array_equal(t.truncated, [0, 1, 0, 0, 1, 0])


def test_bad_transitions_are_rejected():
    buf = ReplayBuffer((3,), 2, ReplayConfig(capacity=8))
    good = _batch(2)
    with pytest.raises(ValueError, match="Transition.a_h has shape"):
        buf.add(good._replace(a_h=np.zeros((2, 3))))
    with pytest.raises(ValueError, match="a_h contains NaN"):
        buf.add(good._replace(a_h=np.full((2, 2), np.nan)))
    with pytest.raises(ValueError, match="reward contains NaN"):
        buf.add(good._replace(reward=np.array([0.0, np.inf])))
    with pytest.raises(ValueError, match="empty replay buffer"):
        buf.sample(4, np.random.default_rng(0))
    with pytest.raises(ValueError, match="capacity must be a positive int"):
        ReplayConfig(capacity=0)
    with pytest.raises(ValueError, match="eps must be > 0"):
        ReplayConfig(eps=0.0)
    with pytest.raises(ValueError, match="weight_norm"):
        ReplayConfig(weight_norm="max")


def test_new_transitions_get_the_max_priority():
    buf = ReplayBuffer((3,), 2, ReplayConfig(capacity=8))
    buf.add(_batch(2))
    buf.update_priorities(np.array([0, 1]), np.array([0.5, 7.0]))
    buf.add(_batch(1, start=2))
    np.testing.assert_allclose(buf.sampler.tree.leaves()[:3], [0.5, 7.0, 7.0])


@pytest.mark.parametrize("alpha", [1.0, 0.5])
def test_sampling_frequencies_match_priorities(alpha):
    k = np.array([1.0, 2.0, 3.0, 4.0, 10.0, 0.2])
    buf = ReplayBuffer((3,), 2, ReplayConfig(capacity=8, alpha=alpha))
    buf.add(_batch(len(k)))
    buf.update_priorities(np.arange(len(k)), k)
    rng = np.random.default_rng(123)
    draws = np.concatenate([buf.sample(128, rng).indices for _ in range(200)])  # 25,600 draws
    counts = np.bincount(draws, minlength=8)
    assert counts[len(k):].sum() == 0  # never an empty slot
    expected = sampling_probabilities(k, alpha) * draws.size
    chi2 = float(((counts[: len(k)] - expected) ** 2 / expected).sum())
    assert chi2 < 20.5, (chi2, counts, expected)  # chi-square, 5 dof, p = 0.001 critical value 20.5


def test_is_weights_of_sampled_items_buffer_normalised():
    k = np.array([1.0, 2.0, 4.0, 1.0])  # P = k / 8, P_min = 1/8
    buf = ReplayBuffer((3,), 2, ReplayConfig(capacity=4, beta=1.0, weight_norm="buffer"))
    buf.add(_batch(4))
    buf.update_priorities(np.arange(4), k)
    b = buf.sample(64, np.random.default_rng(0))
    expected = (k[b.indices] / 8 / (1 / 8)) ** -1.0  # (n P_i)^-1 / (n P_min)^-1 = P_min / P_i
    np.testing.assert_allclose(b.weights, expected, rtol=1e-6)
    assert set(np.unique(b.weights).round(6)) == {1.0, 0.5, 0.25}


def test_is_weights_batch_normalised_by_the_batch_max():
    k = np.array([1.0, 2.0, 4.0, 0.01])  # slot 3 is (almost) never drawn in a batch of 4
    buf = ReplayBuffer((3,), 2, ReplayConfig(capacity=4, beta=0.5))
    buf.add(_batch(4))
    buf.update_priorities(np.arange(4), k)
    b = buf.sample(4, np.random.default_rng(1))
    p = k[b.indices] / k.sum()
    expected = (4 * p) ** -0.5 / ((4 * p) ** -0.5).max()
    np.testing.assert_allclose(b.weights, expected, rtol=1e-6)
    assert b.weights.max() == pytest.approx(1.0)


def test_uniform_sampler_has_unit_weights():
    buf = ReplayBuffer((3,), 2, ReplayConfig(capacity=8, prioritized=False))
    buf.add(_batch(8))
    b = buf.sample(1000, np.random.default_rng(0))
    assert np.all(b.weights == 1.0)
    counts = np.bincount(b.indices, minlength=8)
    assert counts.min() > 80  # each of 8 slots expected 125 times


def test_sampling_is_deterministic_under_a_seed_and_state_dict_round_trips():
    buf = ReplayBuffer((3,), 2, ReplayConfig(capacity=16))
    buf.add(_batch(12, human_every=4))
    buf.update_priorities(np.arange(12), np.linspace(0.1, 3.0, 12))
    other = ReplayBuffer((3,), 2, ReplayConfig(capacity=16))
    blob = io.BytesIO()
    torch.save(buf.state_dict(), blob)  # checkpoint file round trip
    blob.seek(0)
    other.load_state_dict(torch.load(blob, weights_only=True))
    assert other.n_human == buf.n_human == 3
    a, b = buf.sample(32, np.random.default_rng(5)), other.sample(32, np.random.default_rng(5))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    buf.add(_batch(1, start=50))
    other.add(_batch(1, start=50))
    np.testing.assert_array_equal(buf.sampler.tree.nodes, other.sampler.tree.nodes)


def test_prioritized_sampler_rejects_bad_priorities():
    s = PrioritizedSampler(4, 1.0, 1.0, 1e-3)
    with pytest.raises(ValueError, match="finite and > 0"):
        s.update(np.array([0]), np.array([0.0]))


def test_human_ring_keeps_demonstrations_past_the_rl_ring():
    cfg = ReplayConfig(capacity=4, human_capacity=3)
    buf = ReplayBuffer((3,), 2, cfg)
    idx = buf.add(_batch(4, human_every=2))  # rows 0, 2 human
    assert idx.tolist() == [4, 0, 5, 1]  # human rows go to slots capacity.., RL rows to 0..
    for start in (10, 20, 30):  # 12 more RL rows: the RL ring turns over three times
        buf.add(_batch(4, start=start))
    assert len(buf) == 6 and buf.n_human == 2 and buf.size == 4 and buf.h_size == 2
    np.testing.assert_array_equal(buf.get(np.array([4, 5])).reward, [0, 2])  # the demonstrations survive
    assert buf.get(np.array([4, 5])).delta.all()
    with pytest.raises(IndexError, match=r"\[4, 6\)"):
        buf.get(np.array([6]))  # an empty human slot
    with pytest.raises(ValueError, match=r"4 human\) at once"):
        buf.add(_batch(4, start=40, human_every=1))  # more than the human ring holds
    buf.add(_batch(3, start=40, human_every=1))
    buf.add(_batch(1, start=43, human_every=1))  # the 3-slot human ring overwrites its oldest
    assert buf.h_size == 3 and buf.n_human == 3
    np.testing.assert_array_equal(np.sort(buf.get(np.arange(4, 7)).reward), [41, 42, 43])
    with pytest.raises(ValueError, match="human_capacity must be an int >= 0"):
        ReplayConfig(human_capacity=-1)


@pytest.mark.parametrize("prioritized", [True, False])
def test_sampling_spans_both_rings_and_only_stored_slots(prioritized):
    buf = ReplayBuffer((3,), 2, ReplayConfig(capacity=8, human_capacity=8, prioritized=prioritized))
    buf.add(_batch(6, human_every=3))  # 2 human (slots 8, 9), 4 RL (slots 0-3); 10 slots empty
    b = buf.sample(4000, np.random.default_rng(0))
    stored = {0, 1, 2, 3, 8, 9}
    assert set(b.indices.tolist()) == stored  # every stored slot drawn, no empty one
    counts = np.bincount(b.indices, minlength=16)[sorted(stored)]
    assert counts.min() > 4000 / 6 * 0.8  # equal priorities (new slots): about uniform
    assert b.delta[np.isin(b.indices, [8, 9])].all() and not b.delta[b.indices < 8].any()


def test_human_ring_round_trips_and_refuses_a_smaller_buffer():
    buf = ReplayBuffer((3,), 2, ReplayConfig(capacity=4, human_capacity=4))
    buf.add(_batch(7, human_every=2))
    buf.update_priorities(np.array([0, 4]), np.array([2.0, 0.5]))
    other = ReplayBuffer((3,), 2, ReplayConfig(capacity=4, human_capacity=4))
    blob = io.BytesIO()
    torch.save(buf.state_dict(), blob)
    blob.seek(0)
    state = torch.load(blob, weights_only=True)
    other.load_state_dict(state)
    assert ((other.size, other.h_size, other.h_pos, other.n_human) == (buf.size, buf.h_size, buf.h_pos, buf.n_human)
            == (3, 4, 0, 4))
    a, b = buf.sample(16, np.random.default_rng(1)), other.sample(16, np.random.default_rng(1))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="human-capacity to at least"):
        ReplayBuffer((3,), 2, ReplayConfig(capacity=4, human_capacity=0)).load_state_dict(state)
