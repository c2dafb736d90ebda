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
