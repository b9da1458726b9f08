"""Where the machine's parts are at a measured state: what machine_markers draws (pure).

Slider i sits at b_i = rho_i e_i on rail i (the actuator's travel over the workspace, along
axis i); leg i joins b_i to the platform point c_i = P = FK(rho); the workspace cube's twelve
edges frame it all. Positions in m, frame ``orthoglide_base``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orthoglide_ros.core.kinematics import FloatArray, forward_kinematics
from orthoglide_ros.core.machine import MachineDescription


@dataclass(frozen=True)
class MachineGeometry:
    """Segments as (start, end) pairs and points, m."""

    rails: FloatArray        # (3, 2, 3): actuator i's range [actuator_min, actuator_max] along e_i
    sliders: FloatArray      # (3, 3): b_i
    legs: FloatArray         # (3, 2, 3): b_i -> P
    platform: FloatArray     # (3,): P
    cube_edges: FloatArray   # (12, 2, 3)


def machine_geometry(machine: MachineDescription, actuators: FloatArray) -> MachineGeometry:
    """The parts at actuator positions ``actuators`` (3,); KinematicsError without FK solution."""
    workspace = machine.workspace
    axes = np.eye(3)
    platform = forward_kinematics(actuators, machine.leg_length)
    sliders = np.asarray(actuators, dtype=np.float64)[:, np.newaxis] * axes
    rails = np.stack([workspace.actuator_min * axes, workspace.actuator_max * axes], axis=1)
    legs = np.stack([sliders, np.broadcast_to(platform, (3, 3))], axis=1)
    return MachineGeometry(rails=rails, sliders=sliders, legs=legs, platform=platform,
                           cube_edges=workspace.edges)
