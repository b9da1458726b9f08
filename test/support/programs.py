"""Helpers of the part-program tests: a program's toolpath as an independent polyline, and the
tool's speed against the programmed feed of the move it is on."""
from __future__ import annotations

import numpy as np

from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.program.toolpath import ArcMove, Program


def segment_distances(p: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Distance of every sample to every segment of ``polyline``, (samples, segments), m."""
    start, end = polyline[:-1], polyline[1:]
    span = end - start
    lengths = np.maximum(np.einsum('ij,ij->i', span, span), 1e-30)
    fraction = np.clip(np.einsum('nij,ij->ni', p[:, np.newaxis, :] - start, span) / lengths, 0, 1)
    nearest = start + fraction[:, :, np.newaxis] * span
    return np.linalg.norm(p[:, np.newaxis, :] - nearest, axis=2)


def programmed_polyline(program: Program, machine: MachineDescription
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The program's toolpath as vertices, each segment's speed limit (F, or the machine's feed
    limit for G0) and whether it is a rapid: an independent cut of the moves (0.1 um chords)."""
    vertices = [program.motions[0].start]
    speeds, rapid = [], []
    for motion in program.motions:
        points = motion.points(1e-7) if isinstance(motion, ArcMove) else motion.end[np.newaxis]
        vertices.extend(points)
        speeds += [machine.max_feed_velocity if motion.rapid else motion.feed] * len(points)
        rapid += [motion.rapid] * len(points)
    return np.array(vertices), np.array(speeds), np.array(rapid)


def feed_ratios(p: np.ndarray, v: np.ndarray, program: Program, machine: MachineDescription,
                override: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's speed as a fraction of what the move it is closest to allows (F x
    override within the machine's feed limit; a rapid the feed limit), and whether that move
    is a feed move."""
    vertices, speeds, rapid = programmed_polyline(program, machine)
    closest = np.concatenate([np.argmin(segment_distances(p[i:i + 2000], vertices), axis=1)
                              for i in range(0, len(p), 2000)])
    allowed = np.where(rapid, machine.max_feed_velocity,
                       np.minimum(speeds * override, machine.max_feed_velocity))
    return np.linalg.norm(v, axis=1) / allowed[closest], ~rapid[closest]
