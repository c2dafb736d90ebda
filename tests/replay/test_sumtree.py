"""Sum tree against hand-drawn trees."""

import numpy as np
import pytest

from hiril.replay.sumtree import SumTree


def test_four_leaves_match_the_drawn_tree():
    #            10
    #         /      \
    #        3        7
    #       / \      / \
    #      1   2    3   4
    t = SumTree(4)
    t.update(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    assert t.n_leaves == 4 and t.depth == 2
    np.testing.assert_array_equal(t.nodes[1:], [10, 3, 7, 1, 2, 3, 4])
    assert t.total == 10.0
    # Prefix sums: [0,1) -> 0, [1,3) -> 1, [3,6) -> 2, [6,10) -> 3.
    values = np.array([0.0, 0.99, 1.0, 2.99, 3.0, 5.99, 6.0, 9.99])
    np.testing.assert_array_equal(t.find(values), [0, 0, 1, 1, 2, 2, 3, 3])


def test_update_refreshes_every_ancestor():
    t = SumTree(4)
    t.update(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    t.update(2, 0.5)
    #            7.5
    #         /      \
    #        3       4.5
    #       / \      / \
    #      1   2  0.5   4
    np.testing.assert_array_equal(t.nodes[1:], [7.5, 3, 4.5, 1, 2, 0.5, 4])
    np.testing.assert_array_equal(t.get(np.array([2, 3])), [0.5, 4.0])


def test_non_power_of_two_capacity_is_padded_with_empty_leaves():
    #                   6
    #           /               \
    #          6                 0
    #       /     \           /     \
    #      3       3         0       0
    #     / \     / \       / \     / \
    #    1   2   0   3     -   -   -   -      (leaves 5-7 are padding)
    t = SumTree(5)
    assert t.n_leaves == 8 and t.depth == 3
    t.update(np.array([0, 1, 3]), np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(t.nodes[1:8], [6, 6, 0, 3, 3, 0, 0])
    np.testing.assert_array_equal(t.leaves(), [1, 2, 0, 3, 0])
    # Leaf 2 has zero mass and is never found; values at/after the total land on the last non-empty leaf.
    np.testing.assert_array_equal(t.find(np.array([0.5, 1.0, 2.999, 3.0, 5.999, 6.0])), [0, 1, 1, 3, 3, 3])


def test_duplicate_indices_last_write_wins():
    t = SumTree(2)
    t.update(np.array([1, 1]), np.array([5.0, 2.0]))
    np.testing.assert_array_equal(t.nodes[1:], [2, 0, 2])


def test_single_slot_tree():
    t = SumTree(1)
    t.update(0, 3.0)
    assert t.total == 3.0
    np.testing.assert_array_equal(t.find(np.array([0.0, 2.5])), [0, 0])


def test_state_dict_round_trip_rebuilds_inner_nodes():
    t = SumTree(6)
    t.update(np.arange(6), np.array([0.5, 1.5, 2.0, 0.0, 4.0, 1.0]))
    u = SumTree(6)
    u.load_state_dict(t.state_dict())
    np.testing.assert_array_equal(u.nodes, t.nodes)
    with pytest.raises(ValueError, match="capacity mismatch"):
        SumTree(7).load_state_dict(t.state_dict())


def test_bad_input_is_rejected_with_clear_errors():
    with pytest.raises(ValueError, match="capacity must be >= 1"):
        SumTree(0)
    with pytest.raises(TypeError, match="capacity must be an int"):
        SumTree(3.0)
    t = SumTree(4)
    with pytest.raises(ValueError, match="total mass is 0"):
        t.find(np.array([0.0]))
    with pytest.raises(ValueError, match="finite and >= 0"):
        t.update(0, -1.0)
    with pytest.raises(ValueError, match="finite and >= 0"):
        t.update(0, np.nan)
    with pytest.raises(IndexError, match="out of range"):
        t.update(4, 1.0)
    with pytest.raises(TypeError, match="integers"):
        t.get(np.array([0.5]))


def _reference_update(nodes, n_leaves, index, mass):
    """The textbook sum tree, one row at a time: set the leaf, then re-add each ancestor's children."""
    for i, m in zip(np.atleast_1d(index), np.broadcast_to(mass, np.shape(np.atleast_1d(index)))):
        j = int(i) + n_leaves
        nodes[j] = m
        j //= 2
        while j >= 1:
            nodes[j] = nodes[2 * j] + nodes[2 * j + 1]
            j //= 2


def _reference_find(nodes, n_leaves, value):
    j = 1
    while j < n_leaves:
        left = nodes[2 * j]
        if value >= left and nodes[2 * j + 1] > 0.0:
            value, j = value - left, 2 * j + 1
        else:
            j = 2 * j
    return j - n_leaves


@pytest.mark.parametrize("capacity", [1, 2, 5, 64, 1000])
def test_vectorised_update_and_find_equal_the_row_by_row_tree_bitwise(capacity):
    # The batched NumPy update / search must be the per-row algorithm exactly (same sums in the same
    # order), so that sampling, and hence training, does not change with the batch implementation.
    rng = np.random.default_rng(capacity)
    t = SumTree(capacity)
    ref = np.zeros_like(t.nodes)
    for _ in range(60):
        n = int(rng.integers(1, 40))
        idx = rng.integers(0, capacity, n)  # duplicates included: the last one wins in both
        mass = rng.random(n) * 10.0 ** rng.uniform(-4, 4, n) * (rng.random(n) > 0.2)  # some zero-mass leaves
        t.update(idx, mass)
        _reference_update(ref, t.n_leaves, idx, mass)
        np.testing.assert_array_equal(t.nodes, ref)
        if t.total > 0:
            values = np.concatenate([rng.random(50) * t.total, [0.0, t.total, np.nextafter(t.total, 0.0)]])
            expect = [_reference_find(ref, t.n_leaves, v) for v in values]
            got = t.find(values)
            np.testing.assert_array_equal(got, expect)
            assert np.all(t.get(got) > 0)  # never a zero-mass leaf
