"""Euclidean geometry on points and segments (pure numpy, m)."""
from __future__ import annotations

from functools import cached_property

import numpy as np

from orthoglide_ros.core.kinematics import FloatArray


def row_dots(a: FloatArray, b: FloatArray) -> np.ndarray:
    """a_i . b_i of each row of (N, k) arrays, coordinate by coordinate: np.sum(a * b, axis=1)
    takes eight times as long on long arrays and einsum three times (a matrix product would
    be faster still, but OpenBLAS then starts threads that spin on the other core), and a
    100,000-segment path needs a dozen of these before it moves."""
    out = a[:, 0] * b[:, 0]
    for k in range(1, a.shape[1]):
        out += a[:, k] * b[:, k]
    return out


def row_norms(vectors: FloatArray) -> np.ndarray:
    """|v| of each row of (N, k) vectors (:func:`row_dots`)."""
    return np.sqrt(row_dots(vectors, vectors))


class Polyline:
    """Points (N, 3) m with their chords, the chords' lengths and each point's length along
    the polyline (from the first), each computed once, when first asked for. A path of
    100,000 segments is checked by the guard rules, fitted and timed before it moves, and
    each pass over its arrays costs ~0.5-1 ms."""

    def __init__(self, points: FloatArray) -> None:
        self.points = np.asarray(points, dtype=np.float64)

    @classmethod
    def of(cls, points: 'FloatArray | Polyline') -> 'Polyline':
        """``points`` as a Polyline (itself when it is one already)."""
        return points if isinstance(points, Polyline) else cls(points)

    def __len__(self) -> int:
        return len(self.points)

    @cached_property
    def chords(self) -> FloatArray:
        """(N - 1, 3) m: points[i + 1] - points[i]."""
        return np.diff(self.points, axis=0)

    @cached_property
    def lengths(self) -> np.ndarray:
        """(N - 1,) m: each chord's length."""
        return row_norms(self.chords)

    @cached_property
    def along(self) -> np.ndarray:
        """(N,) m: each point's length along the polyline from the first."""
        return np.concatenate([[0.0], np.cumsum(self.lengths)])


def segment_distance(points: FloatArray, starts: FloatArray, ends: FloatArray) -> np.ndarray:
    """Distance of points (..., 3) from the segments [starts, ends] (..., 3), broadcast, m.

    The closest point of a segment is start + f (end - start) with f the projection clipped to
    [0, 1]; a segment of length zero is its start point.
    """
    direction = ends - starts
    length2 = np.sum(direction ** 2, axis=-1)
    fraction = np.clip(np.sum((points - starts) * direction, axis=-1)
                       / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    return np.linalg.norm(points - (starts + fraction[..., np.newaxis] * direction), axis=-1)
