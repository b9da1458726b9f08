"""The demo job's geometry: inside the workspace, the shapes it claims, continuous."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orthoglide_ros.core.errors import WorkspaceError
from orthoglide_ros.tools.jobs import helix, pocket_job, rectangle_passes, wave_contour
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.core.workspace import design_workspace


@pytest.fixture(scope='module')
def job():
    return pocket_job(load_machine().workspace)


def test_the_job_stays_in_the_workspace_and_is_continuous(job) -> None:
    workspace = load_machine().workspace
    assert [segment.name for segment in job] == ['rapid to clearance', 'helical entry',
                                                 'pocket passes', '3D contour', 'retract']
    for previous, following in zip(job, job[1:]):
        gap = np.linalg.norm(following.points[0] - previous.points[-1])
        assert gap < 0.02, (previous.name, following.name, gap)
    for segment in job:
        assert np.all(workspace.contains(segment.points))
    assert np.allclose(job[0].points[0], 0.0) and np.allclose(job[-1].points[-1], 0.0)


def test_helix_radius_pitch_and_spacing() -> None:
    points = helix(np.array([0.01, -0.02]), 0.005, 0.0, -0.01, 2.0, 0.0005)
    radius = np.hypot(points[:, 0] - 0.01, points[:, 1] + 0.02)
    assert np.allclose(radius, 0.005)
    assert points[0, 2] == 0.0 and points[-1, 2] == pytest.approx(-0.01)
    assert np.all(np.diff(points[:, 2]) < 0)
    assert np.max(np.linalg.norm(np.diff(points, axis=0), axis=1)) <= 0.0005 + 1e-12


def test_rectangle_passes_grow_to_the_pocket_size() -> None:
    points = rectangle_passes(np.array([0.0, 0.0]), np.array([0.03, 0.02]), 0.008, -0.01)
    assert np.allclose(points[:, 2], -0.01)
    assert np.max(np.abs(points[:, 0])) == pytest.approx(0.03)
    assert np.max(np.abs(points[:, 1])) == pytest.approx(0.02)
    assert len(points) == 5 * 3   # insets 8, 16 mm and the full 20 mm


def test_wave_contour_is_closed_and_made_of_short_segments() -> None:
    points = wave_contour(np.array([0.0, 0.0]), np.array([0.02, 0.01]), 0.0, 0.002, 3, 0.0005)
    assert np.allclose(points[0], points[-1])
    assert np.max(np.linalg.norm(np.diff(points, axis=0), axis=1)) < 0.0006
    assert np.max(points[:, 2]) == pytest.approx(0.002, abs=1e-5)


def test_a_job_that_leaves_the_cube_is_refused() -> None:
    """The job starts at the isotropic point: a cube that excludes it must refuse the job."""
    shifted = dataclasses.replace(design_workspace(0.31025), cube_min=0.001, cube_max=0.05)
    with pytest.raises(WorkspaceError, match='leaves the workspace cube'):
        pocket_job(shifted)
