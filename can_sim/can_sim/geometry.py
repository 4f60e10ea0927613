"""
Exact, vectorised planar geometry used for contacts and clearances.

The robot is a set of capsules (a segment with a radius; the point mass is a capsule of zero
length), obstacles are circles and door pieces are axis-aligned rectangles. Every function
broadcasts over leading dimensions; points are ``(..., 2)`` arrays. Units: metres.
"""

import numpy as np

DOOR_HALF_LENGTH = 1.5
"""Half-length along y of each door wall segment, below and above the doorway, m.

Fixed (not in DoorConfig) because DoorState does not carry it and S_i must be rebuilt from
messages alone.
"""


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    # Written out (not einsum) so the result per env does not depend on the batch size.
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1]


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to segments ``[a, b]`` (a == b is allowed)."""
    ab = b - a
    ap = p - a
    den = _dot(ab, ab)
    t = _dot(ap, ab) / np.where(den > 0.0, den, 1.0)
    t = np.clip(t, 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.sqrt(_dot(d, d))


def point_rect_distance(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to rectangles ``[lo, hi]`` (0 inside)."""
    g = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return np.sqrt(_dot(g, g))


def segment_intersects_rect(a: np.ndarray, b: np.ndarray, lo: np.ndarray,
                            hi: np.ndarray) -> np.ndarray:
    """Whether segments ``[a, b]`` meet rectangles ``[lo, hi]`` (Liang-Barsky clipping)."""
    d = b - a
    safe = np.where(d != 0.0, d, 1.0)
    t1 = (lo - a) / safe
    t2 = (hi - a) / safe
    flat = d == 0.0
    inside = (a >= lo) & (a <= hi)
    t_in = np.where(flat, np.where(inside, 0.0, np.inf), np.minimum(t1, t2))
    t_out = np.where(flat, np.where(inside, 1.0, -np.inf), np.maximum(t1, t2))
    t_enter = np.maximum(t_in.max(axis=-1), 0.0)
    t_exit = np.minimum(t_out.min(axis=-1), 1.0)
    return t_enter <= t_exit


def segment_rect_distance(a: np.ndarray, b: np.ndarray, lo: np.ndarray,
                          hi: np.ndarray) -> np.ndarray:
    """
    Distance between segments ``[a, b]`` and rectangles ``[lo, hi]`` (0 when they meet).

    Two disjoint convex sets in the plane are closest at a vertex of one of them, so the
    distance is the least of the endpoint-to-rectangle and corner-to-segment distances.
    """
    d = np.minimum(point_rect_distance(a, lo, hi), point_rect_distance(b, lo, hi))
    for cx, cy in ((0, 0), (0, 1), (1, 0), (1, 1)):
        corner = np.stack([(lo, hi)[cx][..., 0], (lo, hi)[cy][..., 1]], axis=-1)
        d = np.minimum(d, point_segment_distance(corner, a, b))
    return np.where(segment_intersects_rect(a, b, lo, hi), 0.0, d)


def door_distance(a: np.ndarray, b: np.ndarray, wall_x: np.ndarray, thickness,
                  low: np.ndarray, high: np.ndarray, is_open: np.ndarray,
                  half_length: float = DOOR_HALF_LENGTH) -> np.ndarray:
    """
    Least distance from robot segments (N, S, 2) to a door's blocking boxes, (N, S).

    The door is the lower wall [low - 2 half_length, low], the upper wall
    [high, high + 2 half_length] and, while closed, the panel [low, high] (all in y), each
    spanning wall_x +- thickness / 2 in x. Pass ``a is b`` for point robots (fast path).
    """
    thickness = np.asarray(thickness, dtype=np.float64)
    if thickness.ndim:
        thickness = thickness[:, None]
    wx = wall_x[:, None]
    lo = low[:, None]
    hi = high[:, None]
    if a is b:
        # Point: distance to a box is the norm of the per-axis gaps.
        gx = np.maximum(np.abs(a[..., 0] - wx) - 0.5 * thickness, 0.0)
        y = a[..., 1]
        g_lower = np.maximum(np.maximum(y - lo, lo - 2.0 * half_length - y), 0.0)
        g_upper = np.maximum(np.maximum(hi - y, y - hi - 2.0 * half_length), 0.0)
        g_full = np.maximum(np.maximum(y - hi - 2.0 * half_length, lo - 2.0 * half_length - y),
                            0.0)
        gy = np.where(is_open[:, None], np.minimum(g_lower, g_upper), g_full)
        return np.hypot(gx, gy)
    x_lo = wx - 0.5 * thickness
    x_hi = wx + 0.5 * thickness

    def box(y_lo, y_hi):
        lo_c = np.stack(np.broadcast_arrays(x_lo, y_lo), axis=-1)
        hi_c = np.stack(np.broadcast_arrays(x_hi, y_hi), axis=-1)
        return segment_rect_distance(a, b, lo_c, hi_c)

    d_lower = box(lo - 2.0 * half_length, lo)
    d_upper = box(hi, hi + 2.0 * half_length)
    d_panel = box(lo, hi)
    d_open = np.minimum(d_lower, d_upper)
    return np.where(is_open[:, None], d_open, np.minimum(d_open, d_panel))
