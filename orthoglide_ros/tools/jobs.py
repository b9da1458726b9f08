"""Machining-like jobs as polylines of tool points (m): what the demo and the tests send.

A job is a list of straight-segment paths in the frame ``orthoglide_base`` (each becomes one
nav_msgs/Path on the trajectory node's ``path`` topic). The pocket job is what a CAM program
would emit for a rectangular pocket: a rapid to a clearance point, a helical entry, concentric
rectangular passes, a 3D contour built from many short segments, and a retract. Every point
stays inside the workspace cube, which ``pocket_job`` checks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from orthoglide_ros.core.errors import WorkspaceError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.workspace import WorkspaceDesign


@dataclass(frozen=True)
class JobSegment:
    """One path of a job: a name for progress messages and its points (N, 3), m."""

    name: str
    points: FloatArray


def helix(centre: FloatArray, radius: float, top: float, bottom: float, turns: float,
          step: float) -> FloatArray:
    """A helix about the z axis through ``centre`` (x, y), from z = top down to z = bottom.

    Points are spaced about ``step`` apart along the helix (m).
    """
    length = math.hypot(2 * math.pi * radius * turns, top - bottom)
    angles = np.linspace(0.0, 2 * math.pi * turns, max(2, int(math.ceil(length / step)) + 1))
    return np.column_stack([centre[0] + radius * np.cos(angles), centre[1] + radius * np.sin(angles),
                            np.linspace(top, bottom, angles.size)])


def rectangle_passes(centre: FloatArray, half_size: FloatArray, stepover: float, z: float
                     ) -> FloatArray:
    """Concentric rectangles about ``centre`` from the inside out, joined by short moves."""
    loops = []
    smallest = float(min(half_size))
    for inset in [*np.arange(stepover, smallest, stepover), smallest]:
        half = half_size - (smallest - inset)
        x0, x1 = centre[0] - half[0], centre[0] + half[0]
        y0, y1 = centre[1] - half[1], centre[1] + half[1]
        loops.append(np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z], [x0, y0, z]]))
    return np.concatenate(loops)


def wave_contour(centre: FloatArray, half_size: FloatArray, z: float, amplitude: float,
                 waves: int, step: float) -> FloatArray:
    """A closed rectangular contour whose height follows z + amplitude*sin(waves * phase),
    in straight segments about ``step`` long (a 3D contour from many short segments)."""
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]], dtype=float) * half_size
    perimeter = 4.0 * (half_size[0] + half_size[1])
    count = int(math.ceil(perimeter / step))
    edge_lengths = np.linalg.norm(np.diff(corners, axis=0), axis=1)
    distance = np.linspace(0.0, perimeter, count + 1)
    cumulative = np.concatenate([[0.0], np.cumsum(edge_lengths)])
    xy = np.column_stack([np.interp(distance, cumulative, corners[:, i]) for i in range(2)])
    height = z + amplitude * np.sin(2 * math.pi * waves * distance / perimeter)
    return np.column_stack([centre[0] + xy[:, 0], centre[1] + xy[:, 1], height])


def pocket_job(workspace: WorkspaceDesign, step: float = 0.001) -> list[JobSegment]:
    """The demo job: a rectangular pocket with a helical entry and a 3D wave contour.

    Sized from the workspace cube (about 40 % of its side), centred in it; ``step`` is the
    length of the short segments of the helix and the contour (m).
    """
    middle = 0.5 * (workspace.cube_min + workspace.cube_max)
    span = workspace.side
    centre = np.array([middle, middle])
    half = np.array([0.2 * span, 0.14 * span])
    top, depth = middle + 0.15 * span, middle + 0.05 * span
    entry_radius = 0.04 * span
    clearance = np.array([[centre[0] + entry_radius, centre[1], top]])
    job = [
        JobSegment('rapid to clearance', np.vstack([np.zeros(3), clearance])),
        JobSegment('helical entry', helix(centre, entry_radius, top, depth, 3.0, step)),
        JobSegment('pocket passes', np.vstack([[centre[0] + entry_radius, centre[1], depth],
                                               rectangle_passes(centre, half, 0.03 * span, depth)])),
        JobSegment('3D contour', wave_contour(centre, half + 0.01 * span, depth + 0.02 * span,
                                              0.02 * span, 4, step)),
    ]
    last = job[-1].points[-1]
    job.append(JobSegment('retract', np.array([last, [last[0], last[1], top], [0.0, 0.0, 0.0]])))
    for segment in job:
        if not np.all(workspace.contains(segment.points)):
            raise WorkspaceError(f'job segment {segment.name!r} leaves the workspace cube')
    return job


def random_curve(cube: WorkspaceDesign, rng: np.random.Generator) -> FloatArray:
    """A random smooth curve in the cube (three random harmonics per axis), chords of random,
    smoothly varying length, sometimes with a sharp corner or a straight run spliced in: what
    the path engine's tests and campaign (bench_random_paths) run."""
    middle, half = 0.5 * (cube.cube_min + cube.cube_max), 0.45 * cube.side
    chords = int(rng.integers(30, 1500))
    theta = np.cumsum(rng.uniform(0.3, 1.0, chords + 1))
    theta = (theta - theta[0]) / (theta[-1] - theta[0]) * rng.uniform(1.0, 2 * np.pi)
    harmonics = np.arange(1, 4)
    amplitude = rng.normal(size=(3, 3)) / harmonics
    phase = rng.uniform(0, 2 * np.pi, (3, 3))
    points = np.stack([np.sin(np.outer(theta, harmonics) + phase[k]) @ amplitude[k]
                       for k in range(3)], axis=1)
    points = middle + (points - points.mean(axis=0)) / np.max(np.abs(points - points.mean(axis=0))) \
        * half * rng.uniform(0.2, 1.0)
    if rng.random() < 0.3:       # a straight run to a corner
        corner = points[-1] + rng.uniform(-0.02, 0.02, 3)
        corner = np.clip(corner, cube.cube_min + 1e-3, cube.cube_max - 1e-3)
        points = np.vstack([points, np.linspace(points[-1], corner, 5)[1:]])
    return points
