"""The Foxglove 3D scene of the machine (pure: no rclpy, no server).

Built from :func:`orthoglide_ros.mapping.machine_geometry.machine_geometry` (the same parts
machine_markers draws): the base (the three rails, actuator travel along e_i), the sliders
b_i = rho_i e_i, the legs b_i -> P, the platform at P = FK(rho), the workspace cube, and the
commanded and measured tool paths; plus the transforms orthoglide_base -> slider_i and
orthoglide_base -> tool. Positions in m, frame ``machine.frame_id``.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from foxglove.messages import (Color, CubePrimitive, FrameTransform, FrameTransforms,
                               LinePrimitive, LinePrimitiveLineType, Point3, Pose, Quaternion,
                               SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3)

from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.mapping.machine_geometry import machine_geometry

SLIDER_SIZE = 0.03        # m, edge of a slider's cube
PLATFORM_SIZE = 0.02      # m, the platform's sphere
RAIL_COLOUR = Color(r=0.35, g=0.35, b=0.4, a=1.0)
SLIDER_COLOURS = (Color(r=0.85, g=0.2, b=0.2, a=1.0), Color(r=0.2, g=0.7, b=0.25, a=1.0),
                  Color(r=0.2, g=0.4, b=0.9, a=1.0))
LEG_COLOUR = Color(r=0.9, g=0.6, b=0.1, a=1.0)
PLATFORM_COLOUR = Color(r=0.1, g=0.1, b=0.1, a=1.0)
CUBE_COLOUR = Color(r=0.5, g=0.5, b=0.5, a=0.6)
COMMANDED_COLOUR = Color(r=0.5, g=0.2, b=0.85, a=1.0)
MEASURED_COLOUR = Color(r=1.0, g=0.55, b=0.0, a=1.0)
SLIDER_FRAMES = ('slider_x', 'slider_y', 'slider_z')
TOOL_FRAME = 'tool'


def timestamp(ns: int) -> Timestamp:
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _points(points: FloatArray) -> list[Point3]:
    return [Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in np.reshape(points, (-1, 3))]


def _pose(position: FloatArray) -> Pose:
    return Pose(position=Vector3(x=float(position[0]), y=float(position[1]), z=float(position[2])),
                orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))


def _lines(kind: LinePrimitiveLineType, points: FloatArray, colour: Color, thickness: float
           ) -> LinePrimitive:
    return LinePrimitive(type=kind, pose=_pose(np.zeros(3)), thickness=thickness,
                         scale_invariant=True, points=_points(points), color=colour)


@dataclass
class ToolPath:
    """The newest tool points of one path, thinned: a point closer than ``spacing`` m to the
    previous one is dropped, at most ``size`` kept (the oldest go first)."""

    size: int = 5000
    spacing: float = 2e-4
    points: deque[tuple[float, float, float]] = field(default_factory=deque)

    def add(self, point: FloatArray) -> None:
        if self.points and np.linalg.norm(np.subtract(point, self.points[-1])) < self.spacing:
            return
        self.points.append((float(point[0]), float(point[1]), float(point[2])))
        while len(self.points) > self.size:
            self.points.popleft()

    def extend(self, points: FloatArray) -> None:
        for point in np.reshape(points, (-1, 3)):
            self.add(point)

    def array(self) -> FloatArray:
        return np.array(self.points, dtype=np.float64).reshape(-1, 3)


def machine_scene(machine: MachineDescription, actuators: FloatArray, stamp_ns: int,
                  commanded: FloatArray, measured: FloatArray) -> SceneUpdate:
    """One SceneUpdate: the machine at actuator positions ``actuators`` (3,) m and the two
    tool paths (N, 3) m. KinematicsError when ``actuators`` has no FK solution."""
    geometry = machine_geometry(machine, actuators)
    frame, when = machine.frame_id, timestamp(stamp_ns)

    def entity(name: str, **primitives) -> SceneEntity:
        return SceneEntity(timestamp=when, frame_id=frame, id=name, **primitives)
    size = Vector3(x=SLIDER_SIZE, y=SLIDER_SIZE, z=SLIDER_SIZE)
    return SceneUpdate(entities=[
        entity('base', lines=[_lines(LinePrimitiveLineType.LineList, geometry.rails, RAIL_COLOUR, 6.0)]),
        entity('sliders', cubes=[CubePrimitive(pose=_pose(slider), size=size, color=colour)
                                 for slider, colour in zip(geometry.sliders, SLIDER_COLOURS)]),
        entity('legs', lines=[_lines(LinePrimitiveLineType.LineList, geometry.legs, LEG_COLOUR, 3.0)]),
        entity('platform', spheres=[SpherePrimitive(
            pose=_pose(geometry.platform), color=PLATFORM_COLOUR,
            size=Vector3(x=PLATFORM_SIZE, y=PLATFORM_SIZE, z=PLATFORM_SIZE))]),
        entity('workspace', lines=[_lines(LinePrimitiveLineType.LineList, geometry.cube_edges,
                                          CUBE_COLOUR, 1.5)]),
        entity('commanded_path', lines=[_lines(LinePrimitiveLineType.LineStrip, commanded,
                                               COMMANDED_COLOUR, 2.0)] if len(commanded) > 1 else []),
        entity('measured_path', lines=[_lines(LinePrimitiveLineType.LineStrip, measured,
                                              MEASURED_COLOUR, 2.0)] if len(measured) > 1 else []),
    ])


def machine_transforms(machine: MachineDescription, actuators: FloatArray, stamp_ns: int
                       ) -> FrameTransforms:
    """orthoglide_base -> slider_x/_y/_z (at b_i) and orthoglide_base -> tool (at P)."""
    geometry = machine_geometry(machine, actuators)
    when = timestamp(stamp_ns)

    def transform(child: str, position: FloatArray) -> FrameTransform:
        return FrameTransform(timestamp=when, parent_frame_id=machine.frame_id, child_frame_id=child,
                              translation=Vector3(x=float(position[0]), y=float(position[1]),
                                                  z=float(position[2])),
                              rotation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
    return FrameTransforms(transforms=[transform(name, slider) for name, slider in
                                       zip(SLIDER_FRAMES, geometry.sliders)]
                           + [transform(TOOL_FRAME, geometry.platform)])


# JSON schema of /actuator_limits: the largest actuator velocity (m/s) and acceleration (m/s^2)
# and their negatives, plotted as lines next to the measured and commanded signals.
LIMITS_SCHEMA = {
    'type': 'object',
    'properties': {name: {'type': 'number'} for name in
                   ('velocity', 'velocity_min', 'acceleration', 'acceleration_min')},
}


def actuator_limits(machine: MachineDescription) -> dict[str, float]:
    """The /actuator_limits message: the strictest actuator's limits, with both signs."""
    velocity = float(np.min(machine.max_actuator_velocity))
    acceleration = float(np.min(machine.max_actuator_acceleration))
    return {'velocity': velocity, 'velocity_min': -velocity,
            'acceleration': acceleration, 'acceleration_min': -acceleration}
