"""Arc geometry of the interpreter against independent computations: end points, sense in each
plane (G18 is Z then X), R arcs over and under 180 degrees, helix pitch, extrema, chords."""
from __future__ import annotations

import math

import numpy as np
import pytest

from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.program.interpreter import interpret
from orthoglide_ros.program.settings import InterpreterSettings
from orthoglide_ros.program.toolpath import ArcMove

SETTINGS = InterpreterSettings.from_settings(load_settings())
S = math.sqrt(0.5) * 10.0     # 10 mm at 45 degrees


def arc(text: str) -> ArcMove:
    move = interpret(text, 't.ngc', SETTINGS).motions[-1]
    assert isinstance(move, ArcMove)
    return move


def mm(*values: float) -> np.ndarray:
    return np.array(values) * 1e-3


def rotate(axis: int, angle: float, vector: np.ndarray) -> np.ndarray:
    """Right-handed rotation about coordinate axis ``axis`` (Rodrigues, written out)."""
    k = np.zeros(3)
    k[axis] = 1.0
    return (vector * math.cos(angle) + np.cross(k, vector) * math.sin(angle)
            + k * np.dot(k, vector) * (1 - math.cos(angle)))


@pytest.mark.parametrize('text, midpoint', [
    # G17: X then Y, normal +Z; G2 from +X to -Y is the short way.
    ('G17 G0 X10 Y0 Z0\nG2 X0 Y-10 I-10 J0 F60', (S, -S, 0)),
    ('G17 G0 X10 Y0 Z0\nG3 X0 Y-10 I-10 J0 F60', (-S, S, 0)),
    # G18: Z then X, normal +Y; G2 (clockwise from +Y) from +X to +Z is the short way.
    ('G18 G0 X10 Y0 Z0\nG2 X0 Z10 I-10 K0 F60', (S, 0, S)),
    ('G18 G0 X10 Y0 Z0\nG3 X0 Z10 I-10 K0 F60', (-S, 0, -S)),
    # G19: Y then Z, normal +X; G3 from +Y to +Z is the short way.
    ('G19 G0 X0 Y10 Z0\nG3 Y0 Z10 J-10 K0 F60', (0, S, S)),
    ('G19 G0 X0 Y10 Z0\nG2 Y0 Z10 J-10 K0 F60', (0, -S, -S)),
])
def test_direction_convention_of_each_plane(text: str, midpoint: tuple) -> None:
    move = arc(text)
    np.testing.assert_allclose(move.at(np.array([0.5]))[0], mm(*midpoint), atol=1e-12)
    np.testing.assert_allclose(move.at(np.array([0.0, 1.0])), [move.start, move.end], atol=1e-15)


def test_the_sweep_is_a_right_handed_rotation_about_the_normal() -> None:
    # Independent of the model's formula: rotate the start radius about the plane normal.
    for plane, axis, start, end in (('G17', 2, 'X10 Y0 Z0', 'X0 Y10'), ('G18', 1, 'X0 Y0 Z10', 'X10 Z0'),
                                    ('G19', 0, 'X0 Y10 Z0', 'Y0 Z10')):
        move = arc(f'{plane} G0 {start}\nG3 {end} R10 F60')
        for fraction in (0.25, 0.5, 0.75):
            expected = rotate(axis, move.sweep * fraction, move.start - move.center) + move.center
            np.testing.assert_allclose(move.at(np.array([fraction]))[0], expected, atol=1e-15)
        assert move.sweep == pytest.approx(math.pi / 2), plane


def test_r_arcs_take_the_short_or_the_long_way() -> None:
    # The circles of radius 10 through (10, 0) and (0, -10) have centres (0, 0) and (10, -10).
    short = arc('G0 X10 Y0\nG2 X0 Y-10 R10 F60')
    long = arc('G0 X10 Y0\nG2 X0 Y-10 R-10 F60')
    np.testing.assert_allclose(short.center, mm(0, 0, 0), atol=1e-15)
    np.testing.assert_allclose(long.center, mm(10, -10, 0), atol=1e-15)
    assert short.sweep == pytest.approx(-math.pi / 2)
    assert long.sweep == pytest.approx(-3 * math.pi / 2)
    assert long.length == pytest.approx(0.75 * 2 * math.pi * 0.01)


def test_full_circles_with_ijk_and_the_helix_pitch() -> None:
    full = arc('G0 X10 Y0 Z0\nG2 X10 Y0 I-10 J0 F60')
    assert full.sweep == pytest.approx(-2 * math.pi)
    helix = arc('G0 X10 Y0 Z0\nG3 X10 Y0 Z3 I-10 J0 P3 F60')     # 3 turns, 1 mm pitch
    assert helix.sweep == pytest.approx(6 * math.pi) and helix.rise == pytest.approx(0.003)
    np.testing.assert_allclose(helix.at(np.array([1 / 3, 2 / 3, 1 / 6])),
                               [mm(10, 0, 1), mm(10, 0, 2), mm(-10, 0, 0.5)], atol=1e-12)
    assert helix.length == pytest.approx(math.hypot(3 * 2 * math.pi * 0.01, 0.003))
    # A helix in G18 rises along Y.
    g18 = arc('G18 G0 X10 Y0 Z0\nG2 X10 Y4 Z0 I-10 K0 F60')
    np.testing.assert_allclose(g18.at(np.array([0.5]))[0], mm(-10, 2, 0), atol=1e-12)


@pytest.mark.parametrize('text, low, high', [
    ('G0 X10 Y0\nG3 X0 Y10 I-10 J0 F60', (0, 0, 0), (10, 10, 0)),
    ('G0 X10 Y0\nG3 X-10 Y0 I-10 J0 F60', (-10, 0, 0), (10, 10, 0)),
    ('G0 X10 Y0\nG2 X10 Y0 I-10 J0 F60', (-10, -10, 0), (10, 10, 0)),
    ('G0 X0 Y-5 Z0\nG18 G2 X0 Z10 I0 K5 F60', (0, -5, 0), (5, -5, 10)),
])
def test_bounds_are_the_true_extrema(text: str, low: tuple, high: tuple) -> None:
    move = arc(text)
    lowest, highest = move.bounds()
    np.testing.assert_allclose(lowest, mm(*low), atol=1e-12)
    np.testing.assert_allclose(highest, mm(*high), atol=1e-12)


def test_bounds_contain_a_dense_sampling_and_touch_it() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        x, y, i, j = rng.uniform(-20, 20, 4)
        move = arc(f'G0 X{x:.4f} Y{y:.4f} Z0\nG{rng.choice([2, 3])} X{x:.4f} Y{y:.4f} '
                   f'Z{rng.uniform(-5, 5):.3f} I{i:.4f} J{j:.4f} P{rng.integers(1, 3)} F60')
        dense = move.at(np.linspace(0, 1, 50_001))
        lowest, highest = move.bounds()
        assert np.all(dense >= lowest - 1e-15) and np.all(dense <= highest + 1e-15)
        np.testing.assert_allclose(dense.min(axis=0), lowest, atol=1e-9)
        np.testing.assert_allclose(dense.max(axis=0), highest, atol=1e-9)


def test_chords_stay_within_a_micrometre() -> None:
    move = arc('G0 X40 Y0 Z0\nG3 X-40 Y0 Z2 I-40 J0 F60')
    chords = np.vstack([move.start, move.points(1e-6)])
    fine = move.at(np.linspace(0, 1, 100_001))
    # Distance of every fine point from the chord polyline (the nearest chord).
    worst = 0.0
    for a, b in zip(chords[:-1], chords[1:]):
        direction = (b - a) / np.linalg.norm(b - a)
        along = (fine - a) @ direction
        inside = (along >= 0) & (along <= np.linalg.norm(b - a))
        offsets = fine[inside] - a - np.outer(along[inside], direction)
        if len(offsets):
            worst = max(worst, float(np.linalg.norm(offsets, axis=1).max()))
    assert 0.5e-6 < worst <= 1e-6 + 1e-12


def test_a_spiral_within_the_radius_tolerance_is_continuous() -> None:
    move = arc('G0 X10 Y0\nG3 X-10.009 Y0 I-10 J0 F60')
    fractions = np.linspace(0, 1, 1001)
    radii = np.linalg.norm((move.at(fractions) - move.center)[:, :2], axis=1)
    np.testing.assert_allclose(radii, 0.01 + fractions * 0.009e-3, atol=1e-15)
    np.testing.assert_allclose(move.at(np.array([1.0 - 1e-9]))[0], move.end, atol=1e-9)
