"""The Foxglove scene (pure): the machine's parts where the kinematics put them, the tool paths,
and a shipped layout that reads only streams that exist."""
from __future__ import annotations

import json

import numpy as np
import pytest

from orthoglide_ros.core.errors import KinematicsError
from orthoglide_ros.core.kinematics import forward_kinematics
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.core.paths import foxglove_layout_path
from orthoglide_ros.viz.scene import (ToolPath, actuator_limits, machine_scene,
                                      machine_transforms)

MACHINE = load_machine()
L = MACHINE.leg_length


def _encoded(message) -> bytes:
    return message.encode()


def test_transforms_put_sliders_and_tool_where_the_kinematics_say() -> None:
    rho = np.array([L + 0.01, L - 0.02, L + 0.03])
    transforms = machine_transforms(MACHINE, rho, 1_500_000_000)
    encoded = _encoded(transforms)
    # protobuf doubles of the expected translations appear in the encoding
    for value in (*rho, *forward_kinematics(rho, L)):
        assert np.float64(value).tobytes() in encoded
    for name in (b'slider_x', b'slider_y', b'slider_z', b'tool', MACHINE.frame_id.encode()):
        assert name in encoded


def test_scene_has_every_part_and_both_paths() -> None:
    rho = np.full(3, L)
    measured = np.array([[0.0, 0.0, 0.0], [0.001, 0.0, 0.0], [0.002, 0.001, 0.0]])
    commanded = measured + 0.0005
    encoded = _encoded(machine_scene(MACHINE, rho, 0, commanded, measured))
    for part in (b'base', b'sliders', b'legs', b'platform', b'workspace', b'commanded_path',
                 b'measured_path'):
        assert part in encoded
    for point in (*commanded.ravel(), MACHINE.workspace.cube_min, MACHINE.workspace.cube_max):
        assert np.float64(point).tobytes() in encoded
    without_paths = _encoded(machine_scene(MACHINE, rho, 0, np.zeros((0, 3)), np.zeros((1, 3))))
    assert len(without_paths) < len(encoded)


def test_scene_refuses_actuators_without_a_forward_kinematics_solution() -> None:
    with pytest.raises(KinematicsError):
        machine_scene(MACHINE, np.array([3 * L, 3 * L, 3 * L]), 0, np.zeros((0, 3)), np.zeros((0, 3)))


def test_tool_path_thins_and_bounds_its_points() -> None:
    path = ToolPath(size=5, spacing=1e-3)
    path.extend(np.array([[0.0, 0, 0], [0.0004, 0, 0], [0.0012, 0, 0]]))
    assert path.array().tolist() == [[0.0, 0, 0], [0.0012, 0, 0]]
    path.extend(np.arange(30).reshape(10, 3) * 0.01)
    assert len(path.array()) == 5
    assert path.array()[-1].tolist() == pytest.approx([0.27, 0.28, 0.29])


def test_limits_are_the_strictest_actuators_with_both_signs() -> None:
    limits = actuator_limits(MACHINE)
    assert limits['velocity'] == pytest.approx(min(MACHINE.max_actuator_velocity))
    assert limits['velocity_min'] == -limits['velocity']
    assert limits['acceleration_min'] == -limits['acceleration'] < 0


def test_the_shipped_layout_reads_only_streams_that_exist() -> None:
    """Every topic the layout's panels read is forwarded live, recorded, or made by the node."""
    layout = json.loads(foxglove_layout_path().read_text())
    settings = load_settings()
    provided = ({f'/{t.lstrip("/")}' for t in settings.foxglove.topics}
                | {f'/{t.lstrip("/")}' for t in settings.recorder.topics}
                | {'/scene', '/tf', '/actuator_limits'})
    read = set()
    for config in layout['configById'].values():
        read |= {path['value'].split('.')[0] for path in config.get('paths', [])}
        read |= set(config.get('topics', {}))
        if 'topicToRender' in config:
            read.add(config['topicToRender'])
    assert {'/joint_states', '/joint_command', '/diagnostics', '/scene'} <= read
    assert read <= provided, read - provided
    panels = {name.split('!')[0] for name in layout['configById']}
    assert {'3D', 'Plot', 'DiagnosticSummary', 'StateTransitions'} <= panels
