"""CPU time of every planner call as the trajectory node makes them (pure, no ROS).

The planner is built exactly as ``nodes/trajectory.py`` builds it, reset at the origin, and fed
the demo job (``jobs.pocket_job``) the way the demo sends it: each job step as one path once the
previous one has finished, at ``now + replan_delay``. A simulated clock ticks every half chunk
(the node's fill timer); on each tick ``advance(now)`` and ``sample(20)`` until the reference
is ``lead_time + stall_margin`` ahead, like ``TrajectoryNode._fill``. Every ``follow`` and
``sample`` call is timed with ``time.thread_time`` (CPU of this thread only: the machine may be
shared; and each call's least CPU over 3 identical runs is kept, see :func:`repeated`).
Run: ``nice -n 19 python -m bench.planner_calls``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from orthoglide_ros.safety.rules import GuardLimits
from orthoglide_ros.tools.jobs import pocket_job
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.core.settings import Settings, load_settings
from orthoglide_ros.motion.planner import Planner, PlannerSettings


@dataclass
class CallCosts:
    """CPU seconds of each call, and the seconds of motion produced."""

    follow: list[float] = field(default_factory=list)
    sample: list[float] = field(default_factory=list)
    motion: float = 0.0
    positions: list[np.ndarray] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        samples = np.array(self.sample)
        return {'sample_max': float(samples.max()), 'sample_p99': float(np.percentile(samples, 99)),
                'sample_mean': float(samples.mean()), 'follow_max': float(max(self.follow)),
                'cpu_per_motion_s': float((samples.sum() + sum(self.follow)) / self.motion),
                'motion_s': self.motion, 'sample_calls': len(samples)}


def node_planner() -> tuple[Planner, Settings]:
    """A Planner as TrajectoryNode builds it, from the shipped parameters."""
    settings = load_settings()
    machine = load_machine()
    machine.workspace       # designed once, on first use (~0.1-0.4 s): not a planner call's cost
    planner = Planner(machine, GuardLimits.from_settings(machine, settings.guard),
                      PlannerSettings.from_settings(settings.trajectory))
    return planner, settings


def run_paths(paths: list[np.ndarray], start: np.ndarray | None = None,
              keep_positions: bool = False) -> CallCosts:
    """Send each path after the previous one has finished, sampling like the node's timer."""
    planner, settings = node_planner()
    trajectory = settings.trajectory
    period_ns = planner.settings.period_ns
    samples = int(round(trajectory.chunk_duration * 1e9 / period_ns))
    tick_ns = int(0.5 * trajectory.chunk_duration * 1e9)
    ahead_ns = int((trajectory.lead_time + trajectory.stall_margin) * 1e9)
    delay = int(round(trajectory.replan_delay * 1e9 / period_ns))
    planner.reset(np.zeros(3) if start is None else np.asarray(start, dtype=float))
    costs = CallCosts()
    now_ns = 10 ** 9
    for points in paths:
        began = time.thread_time()
        planner.follow(points, now_ns // period_ns + delay)
        costs.follow.append(time.thread_time() - began)
        first = None
        while planner.state != 'idle':
            now_ns += tick_ns
            planner.advance(now_ns // period_ns)
            while planner.next_index * period_ns <= now_ns + ahead_ns:
                began = time.thread_time()
                chunk = planner.sample(samples)
                costs.sample.append(time.thread_time() - began)
                if chunk is None:
                    break
                first = chunk.stamp_ns if first is None else first
                last = chunk.stamp_ns + int(round(chunk.time_from_start[-1] * 1e9))
                if keep_positions:
                    costs.positions.append(chunk.positions)
            if planner.fault:
                raise RuntimeError(planner.fault)
        costs.motion += (last - first) * 1e-9
    return costs


def repeated(paths: list[np.ndarray], start: np.ndarray | None = None, repeats: int = 3
             ) -> CallCosts:
    """:func:`run_paths` ``repeats`` times; each call's cost is its least over the repeats (the
    calls are the same work every time: the least is the one least disturbed by other load)."""
    runs = [run_paths(paths, start, keep_positions=index == 0) for index in range(repeats)]
    best = runs[0]
    best.sample = list(np.min([run.sample for run in runs], axis=0))
    best.follow = list(np.min([run.follow for run in runs], axis=0))
    return best


def circle_path(radius: float, segments: int) -> np.ndarray:
    angles = np.linspace(0.0, 2.0 * np.pi, segments + 1)[1:]
    return np.stack([radius * np.cos(angles) - radius, radius * np.sin(angles),
                     np.zeros_like(angles)], axis=1)


def main() -> None:
    job = pocket_job(load_machine().workspace)
    cases = {'pocket_job': ([segment.points for segment in job], None),
             '3D contour': ([job[3].points[1:]], job[3].points[0]),
             'circle 3000': ([circle_path(0.04, 3000)], None),
             'circle 20 mm / 1 mm': ([circle_path(0.02, 126)], None)}
    for name, (paths, start) in cases.items():
        costs = repeated(paths, start)
        p = np.concatenate(costs.positions)
        speed = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)) / (len(p) * 1e-3))
        s = costs.summary()
        print(f'{name:22s} sample max {s["sample_max"] * 1e3:7.2f} ms  p99 {s["sample_p99"] * 1e3:6.2f} ms'
              f'  mean {s["sample_mean"] * 1e3:5.2f} ms  follow max {s["follow_max"] * 1e3:7.2f} ms'
              f'  CPU/motion {s["cpu_per_motion_s"]:.3f}  motion {s["motion_s"]:.2f} s'
              f'  mean speed {speed:.3f} m/s')


if __name__ == '__main__':
    main()
