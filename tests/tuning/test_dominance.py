"""Pareto dominance utilities on hand-made objective tables (expected values worked by hand)."""

from __future__ import annotations

import numpy as np

from dipcontrol.tuning.dominance import (
    compare_to_front,
    covers,
    crowding_distance,
    knee_point,
    non_dominated,
    thin_front,
)


def test_non_dominated_on_a_hand_example():
    F = [[1, 5], [2, 2], [3, 3], [5, 1], [2, 2], [1, 6]]
    # [3, 3] is dominated by [2, 2]; [1, 6] by [1, 5]; the equal [2, 2] rows both stay
    assert non_dominated(F).tolist() == [True, True, False, True, True, False]
    assert non_dominated([[2, 2]], against=[[1, 1]]).tolist() == [False]
    assert non_dominated([[2, 2]], against=np.zeros((0, 2))).tolist() == [True]


def test_crowding_distance_on_a_hand_example():
    # objective 0 sorted: rows 0, 1, 2, 3 at 0, 1, 3, 4 (span 4); objective 1: 4, 3, 1, 0
    F = [[0, 4], [1, 3], [3, 1], [4, 0]]
    d = crowding_distance(F)
    assert np.isinf(d[0]) and np.isinf(d[3])
    # row 1: (3 - 0) / 4 + (4 - 1) / 4;  row 2: (4 - 1) / 4 + (3 - 0) / 4
    np.testing.assert_array_equal(d[1:3], [1.5, 1.5])
    # a column without spread divides by 1, not by 0: it adds 0 to the middle row
    np.testing.assert_array_equal(crowding_distance([[0, 1], [1, 1], [2, 1]]), [np.inf, 1.0, np.inf])


def test_thin_front_drops_the_most_crowded_and_keeps_the_extremes():
    F = [[0, 10], [1, 9], [1.1, 8.9], [5, 5], [10, 0]]
    rows = thin_front(F, 4)
    # rows 1 and 2 are the closest pair; row 1's gaps (1.1 + 1.1) / 10 beat row 2's (4 + 4) / 10
    assert rows.tolist() == [0, 2, 3, 4]
    assert thin_front(F, 10).tolist() == [0, 1, 2, 3, 4]
    assert {0, 4} <= set(thin_front(F, 2).tolist())


def test_knee_point_is_nearest_the_scaled_ideal():
    # scaled to [0, 1]: (0, 1), (0.2, 0.3), (0.5, 0.1), (1, 0); distances 1, 0.36, 0.51, 1
    F = [[0, 100], [2, 30], [5, 10], [10, 0]]
    assert knee_point(F) == 1
    assert knee_point([[3, 1], [3, 2]]) == 0  # no spread in the first column


def test_covers_and_compare_to_front():
    front = np.array([[1.0, 4.0], [2.0, 2.0], [4.0, 1.0]])
    assert covers(front, [2.0, 2.0]).tolist() == [False, True, False]
    assert covers(front, [2.0 * (1 - 1e-7), 2.0]).tolist() == [False, True, False]  # within 1e-6
    assert covers(front, [1.9, 2.0]).tolist() == [False, False, False]
    assert compare_to_front(front, [2.0, 2.0]) == {"covered": True, "on_front": True, "dominated_by": None}
    assert compare_to_front(front, [5.0, 5.0]) == {
        "covered": True,
        "on_front": False,
        "dominated_by": [1, 2, 3],
    }
    assert compare_to_front(front, [0.5, 0.5]) == {"covered": False, "on_front": False, "dominated_by": None}
    assert compare_to_front(front, [np.nan, 1.0])["covered"] is False
