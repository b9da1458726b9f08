"""Euclidean geometry on points and segments (pure numpy, m)."""
from __future__ import annotations

import numpy as np

from orthoglide_ros.core.kinematics import FloatArray


def row_norms(vectors: FloatArray) -> np.ndarray:
    """|v| of each row of (N, 3) vectors: np.linalg.norm(axis=1), in a third of its time on
    long arrays (a 100,000-segment path takes a dozen of these before it moves)."""
    return np.sqrt(np.einsum('ij,ij->i', vectors, vectors))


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
