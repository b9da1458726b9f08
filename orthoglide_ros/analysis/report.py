"""The checker's Markdown report with PNG plots (``orthoglide check BAG --report DIR``).

Plots: the actuator signals of the command with their limits (and the measured positions),
the 3D tool path (commanded and measured) in the workspace cube, psi and kappa along the path
with their bounds, and the following and contour errors. Long runs are decimated for drawing
only (at most _PLOT_POINTS per curve); the checks themselves use every sample.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from orthoglide_ros.analysis.checker import (
    CheckReport, commanded_path, contour_errors, following_errors, measured_path,
)
from orthoglide_ros.core.errors import KinematicsError  # noqa: E402
from orthoglide_ros.core.kinematics import conditioning  # noqa: E402
from orthoglide_ros.core.machine import JOINT_NAMES  # noqa: E402

_PLOT_POINTS = 20_000
_DPI = 90


def _every(count: int) -> slice:
    return slice(None, None, max(1, count // _PLOT_POINTS))


def _actuators(report: CheckReport, path: Path) -> bool:
    run = report.run
    name = 'joint_command' if 'joint_command' in run.streams else 'joint_reference'
    stream = run.streams.get(name)
    if stream is None or len(stream) < 2:
        return False
    machine, design = run.machine, run.machine.workspace
    step = _every(len(stream))
    t = run.seconds(stream.times)[step]
    dt = np.diff(stream.times) * 1e-9
    jerk = np.diff(stream.accelerations, axis=0) / np.where(dt > 0, dt, np.nan)[:, np.newaxis]
    rows = (('position [mm]', stream.positions * 1e3, (design.actuator_min * 1e3, design.actuator_max * 1e3)),
            ('velocity [m/s]', stream.velocities, machine.max_actuator_velocity),
            ('acceleration [m/s²]', stream.accelerations, machine.max_actuator_acceleration),
            ('jerk [m/s³]', jerk, machine.max_actuator_jerk))
    figure, axes = plt.subplots(4, 1, figsize=(11, 11), sharex=True, constrained_layout=True)
    for ax, (label, values, limit) in zip(axes, rows):
        times = t if len(values) == len(stream) else run.seconds(stream.times[1:])[step]
        for axis in range(3):
            ax.plot(times, values[step, axis], linewidth=0.8, label=JOINT_NAMES[axis])
        if label.startswith('position'):
            low, high = limit
            if run.measured is not None and len(run.measured.times):
                measured_step = _every(len(run.measured.times))
                ax.plot(run.seconds(run.measured.times)[measured_step],
                        run.measured.positions[measured_step] * 1e3, 'k:', linewidth=0.6)
        else:
            low, high = -float(np.min(limit)), float(np.min(limit))
        for bound in (low, high):
            ax.axhline(bound, color='red', linestyle='--', linewidth=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc='upper right', fontsize=8)
    axes[0].set_title(f'{name} with the machine limits (red; measured positions dotted)')
    axes[-1].set_xlabel('time [s]')
    figure.savefig(path, dpi=_DPI)
    plt.close(figure)
    return True


def _tool_path(report: CheckReport, path: Path) -> bool:
    run = report.run
    try:
        commanded, measured = commanded_path(run), measured_path(run)
    except KinematicsError:
        return False
    if commanded is None and measured is None:
        return False
    design = run.machine.workspace
    figure = plt.figure(figsize=(8, 8), constrained_layout=True)
    ax = figure.add_subplot(projection='3d')
    for start, end in design.edges * 1e3:
        ax.plot(*zip(start, end), color='gray', linewidth=0.6)
    for found, style, label in ((commanded, '-', 'commanded'), (measured, ':', 'measured')):
        if found is not None:
            points = found[1][_every(len(found[1]))] * 1e3
            ax.plot(points[:, 0], points[:, 1], points[:, 2], style, linewidth=1.0, label=label)
    ax.set_xlabel('x [mm]')
    ax.set_ylabel('y [mm]')
    ax.set_zlabel('z [mm]')
    ax.set_title('tool path in the workspace cube')
    ax.legend()
    figure.savefig(path, dpi=_DPI)
    plt.close(figure)
    return True


def _conditioning(report: CheckReport, path: Path) -> bool:
    run = report.run
    limits = run.limits
    figure, (psi_axis, kappa_axis) = plt.subplots(2, 1, figsize=(11, 7), sharex=True,
                                                  constrained_layout=True)
    drawn = False
    for finder, style, label in ((commanded_path, '-', 'commanded'), (measured_path, ':', 'measured')):
        try:
            found = finder(run)
            if found is None:
                continue
            step = _every(len(found[0]))
            indices = conditioning(found[1][step], run.machine.leg_length)
        except KinematicsError:
            continue
        t = run.seconds(found[0][step])
        psi_axis.plot(t, indices.psi_max, style, linewidth=0.8, label=f'psi_max {label}')
        psi_axis.plot(t, indices.psi_min, style, linewidth=0.8, label=f'psi_min {label}')
        kappa_axis.plot(t, indices.kappa, style, linewidth=0.8, label=f'kappa {label}')
        drawn = True
    for bound in (limits.halt_psi_min, limits.halt_psi_max):
        psi_axis.axhline(bound, color='red', linestyle='--', linewidth=0.8)
    for bound in (limits.slow_psi_min, limits.slow_psi_max):
        psi_axis.axhline(bound, color='orange', linestyle=':', linewidth=0.8)
    kappa_axis.axhline(limits.halt_kappa, color='red', linestyle='--', linewidth=0.8)
    kappa_axis.axhline(limits.slow_kappa, color='orange', linestyle=':', linewidth=0.8)
    psi_axis.set_yscale('log')
    psi_axis.set_ylabel('psi (log)')
    kappa_axis.set_ylabel('kappa')
    kappa_axis.set_xlabel('time [s]')
    psi_axis.set_title('velocity amplification factors along the path (halt band red, slow-down orange)')
    for ax in (psi_axis, kappa_axis):
        ax.legend(fontsize=8, loc='upper right')
        ax.grid(alpha=0.3)
    if drawn:
        figure.savefig(path, dpi=_DPI)
    plt.close(figure)
    return drawn


def _errors(report: CheckReport, path: Path) -> bool:
    run = report.run
    following = following_errors(run)
    try:
        contour = contour_errors(run)
    except KinematicsError:
        contour = None
    if following is None and contour is None:
        return False
    figure, ax = plt.subplots(figsize=(11, 5), constrained_layout=True)
    if following is not None:
        times, error = following
        step = _every(len(times))
        for axis in range(3):
            ax.plot(run.seconds(times)[step], error[step, axis] * 1e3, linewidth=0.8,
                    label=f'following {JOINT_NAMES[axis]}')
        limit = run.settings.check.max_following_error * 1e3
        ax.axhline(limit, color='red', linestyle='--', linewidth=0.8)
        ax.axhline(-limit, color='red', linestyle='--', linewidth=0.8)
    if contour is not None:
        times, distances = contour
        step = _every(len(times))
        ax.plot(run.seconds(times)[step], distances[step] * 1e3, 'k', linewidth=0.8, label='contour')
        ax.axhline(run.settings.check.max_contour_error * 1e3, color='black', linestyle='--',
                   linewidth=0.8)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('error [mm]')
    ax.set_title('following error (commanded - measured actuators) and tool-point contour error')
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    figure.savefig(path, dpi=_DPI)
    plt.close(figure)
    return True


_PLOTS = (('actuators.png', 'Actuator signals and limits', _actuators),
          ('tool_path.png', 'Tool path', _tool_path),
          ('conditioning.png', 'psi and kappa along the path', _conditioning),
          ('errors.png', 'Following and contour error', _errors))


def write_report(report: CheckReport, directory: Path) -> list[Path]:
    """Write report.md and the PNG plots that have data into ``directory``; returns the paths."""
    directory.mkdir(parents=True, exist_ok=True)
    run = report.run
    written, sections = [], []
    for filename, title, plot in _PLOTS:
        if plot(report, directory / filename):
            written.append(directory / filename)
            sections.append(f'## {title}\n\n![{title}]({filename})\n')
    lines = [f'# Run check: {Path(run.path).name}', '',
             f'**Result: {"PASS" if report.passed else "FAIL"}**' + (
                 f' ({", ".join(f.name for f in report.failures)})' if report.failures else ''), '',
             f'- bag: `{run.path}`', f'- duration: {run.duration:.3f} s',
             f'- complete: {"no: " + run.truncation if run.truncated else "yes"}',
             f'- machine description: from {run.machine_source}; {run.machine.workspace.summary()}',
             '', '## Topics', '', '| topic | type | messages | rate [Hz] |', '|---|---|---|---|']
    lines += [f'| {t.topic} | {t.type_name} | {t.count} | {t.rate:.1f} |' for t in run.topics]
    lines += ['', '## Checks', '', '| result | check | detail |', '|---|---|---|']
    lines += [f'| {c.status} | {c.name} | {c.detail} |' for c in report.checks]
    lines += ['', '## Events', '']
    if report.events:
        lines += ['| time [s] | source | level | message | state | reason |', '|---|---|---|---|---|---|']
        lines += [f'| {e.time:.3f} | {e.source} | {e.level} | {e.message} | {e.state} | {e.reason} |'
                  for e in report.events]
    else:
        lines.append('none')
    lines.append('')
    markdown = directory / 'report.md'
    markdown.write_text('\n'.join(lines + sections))
    return [markdown] + written
