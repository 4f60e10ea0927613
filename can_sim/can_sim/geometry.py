"""Exact, vectorised planar geometry used for contacts and clearances.

The robot is a set of capsules (a segment with a radius; the point mass is a capsule of zero
length), obstacles are circles and door pieces are axis-aligned rectangles. Every function
broadcasts over leading dimensions; points are ``(..., 2)`` arrays. Units: metres.
"""

import numpy as np


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to segments ``[a, b]`` (a == b is allowed)."""
    ab = b - a
    ap = p - a
    den = np.einsum('...i,...i->...', ab, ab)
    t = np.einsum('...i,...i->...', ap, ab) / np.where(den > 0.0, den, 1.0)
    t = np.clip(t, 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.sqrt(np.einsum('...i,...i->...', d, d))


def point_rect_distance(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to rectangles ``[lo, hi]`` (0 inside)."""
    g = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return np.sqrt(np.einsum('...i,...i->...', g, g))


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
    """Distance between segments ``[a, b]`` and rectangles ``[lo, hi]`` (0 when they meet).

    Two disjoint convex sets in the plane are closest at a vertex of one of them, so the
    distance is the least of the endpoint-to-rectangle and corner-to-segment distances.
    """
    d = np.minimum(point_rect_distance(a, lo, hi), point_rect_distance(b, lo, hi))
    for cx, cy in ((0, 0), (0, 1), (1, 0), (1, 1)):
        corner = np.stack([(lo, hi)[cx][..., 0], (lo, hi)[cy][..., 1]], axis=-1)
        d = np.minimum(d, point_segment_distance(corner, a, b))
    return np.where(segment_intersects_rect(a, b, lo, hi), 0.0, d)
