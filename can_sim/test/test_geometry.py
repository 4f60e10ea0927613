"""Closed-form checks of the planar geometry."""

from can_sim import geometry
import numpy as np


def test_point_segment_distance():
    a = np.array([[0.0, 0.0]] * 4)
    b = np.array([[2.0, 0.0]] * 3 + [[0.0, 0.0]])
    p = np.array([[1.0, 3.0], [-3.0, 4.0], [5.0, 0.0], [3.0, 4.0]])
    np.testing.assert_allclose(geometry.point_segment_distance(p, a, b), [3.0, 5.0, 3.0, 5.0])


def test_point_rect_distance():
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 2.0])
    p = np.array([[0.5, 1.0], [2.0, 1.0], [4.0, 6.0], [-1.0, -1.0]])
    np.testing.assert_allclose(geometry.point_rect_distance(p, lo, hi),
                               [0.0, 1.0, 5.0, np.sqrt(2.0)])


def test_segment_rect_distance_and_intersection():
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    a = np.array([[-1.0, 0.5], [-1.0, 2.0], [2.0, 3.0], [0.2, 0.2], [-1.0, -1.0]])
    b = np.array([[3.0, 0.5], [2.0, 2.0], [3.0, 2.0], [0.3, 0.3], [-1.0, 3.0]])
    np.testing.assert_allclose(geometry.segment_rect_distance(a, b, lo, hi),
                               [0.0, 1.0, 3.0 / np.sqrt(2.0), 0.0, 1.0])
    np.testing.assert_array_equal(geometry.segment_intersects_rect(a, b, lo, hi),
                                  [True, False, False, True, False])


def test_door_distance_point_and_segment_paths_agree():
    rng = np.random.default_rng(0)
    n = 200
    p = rng.uniform(-1.0, 1.0, (n, 1, 2))
    wall_x = rng.uniform(-0.3, 0.3, n)
    low = rng.uniform(-0.5, 0.2, n)
    high = low + 0.3
    is_open = rng.random(n) < 0.5
    fast = geometry.door_distance(p, p, wall_x, 0.05, low, high, is_open)
    slow = geometry.door_distance(p, p.copy(), wall_x, 0.05, low, high, is_open)
    np.testing.assert_allclose(fast, slow, atol=1e-12)
    # A point in the doorway: free when open, inside the panel (0) when closed.
    q = np.zeros((2, 1, 2))
    d = geometry.door_distance(q, q, np.zeros(2), 0.05, np.full(2, -0.2), np.full(2, 0.2),
                               np.array([True, False]))
    np.testing.assert_allclose(d[:, 0], [0.2, 0.0])
