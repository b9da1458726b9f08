"""core.geometry's row products and Polyline against plain numpy."""
from __future__ import annotations

import numpy as np

from orthoglide_ros.core.geometry import Polyline, row_dots, row_norms


def test_row_dots_and_norms_match_numpy() -> None:
    rng = np.random.default_rng(3)
    for shape in ((1, 3), (7, 2), (5000, 3)):
        a, b = rng.normal(size=shape), rng.normal(size=shape)
        np.testing.assert_allclose(row_dots(a, b), np.sum(a * b, axis=1), rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(row_norms(a), np.linalg.norm(a, axis=1), rtol=1e-14)


def test_polyline_holds_its_chords_lengths_and_lengths_along() -> None:
    points = np.random.default_rng(4).normal(size=(100, 3))
    line = Polyline(points)
    assert len(line) == 100
    np.testing.assert_array_equal(line.chords, np.diff(points, axis=0))
    np.testing.assert_allclose(line.lengths, np.linalg.norm(np.diff(points, axis=0), axis=1),
                               rtol=1e-14)
    np.testing.assert_allclose(line.along, np.concatenate(
        [[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]), rtol=1e-13)
    assert line.lengths is line.lengths               # computed once
    assert Polyline.of(line) is line
    np.testing.assert_array_equal(Polyline.of(points.tolist()).points, points)
