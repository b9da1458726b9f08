"""Subcommands ``ik``, ``fk``, ``analyze`` and ``workspace``: the kinematics core at a prompt."""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Callable

import numpy as np

from orthoglide_ros.safety.rules import GuardLimits
from orthoglide_ros.core.kinematics import conditioning, forward_kinematics, inverse_kinematics
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.cli.common import Handler, emit, machine_from_args, settings_from_args


def _finite(text: str) -> float:
    """argparse type: a finite float (NaN and Inf are refused with exit code 2)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text!r} is not a finite number')
    return value


def _vector(values: np.ndarray) -> list[float]:
    return [float(v) for v in values]


def stroke_warning(rho: np.ndarray, machine: MachineDescription) -> str:
    """'' when every actuator position is within the stroke, else the one-line warning.

    The stroke is the workspace's actuator range [actuator_min, actuator_max] (the IK range over
    the cube, docs/kinematics.md): the driver's soft limits and the guard refuse positions
    outside it, so such a configuration is a solution of the equations the machine never takes.
    """
    design = machine.workspace
    outside = [f'rho_{index} = {value * 1e3:.3f} mm' for index, value in enumerate(rho, 1)
               if not design.actuator_min <= value <= design.actuator_max]
    if not outside:
        return ''
    return (f'{", ".join(outside)} outside the actuator stroke '
            f'[{design.actuator_min * 1e3:.3f}, {design.actuator_max * 1e3:.3f}] mm: '
            'the machine cannot take this configuration')


def _mapping(function: Callable[[np.ndarray, float], np.ndarray], key: str,
             result_is_rho: bool) -> Handler:
    """A handler printing ``function(vector, L)`` (IK or FK) as text or as ``{key: [...]}``.

    Both also say whether the actuator positions (the IK result, ``result_is_rho``, or the FK
    input) are within the stroke: ``in_stroke`` and ``warning`` in JSON, the warning on stderr for the text output.
    """
    def handler(args: argparse.Namespace) -> int:
        _collect_vector(args)
        machine = machine_from_args(args)
        given = np.array(args.vector_values)
        result = function(given, machine.leg_length)
        warning = stroke_warning(result if result_is_rho else given, machine)
        design = machine.workspace
        data = {key: _vector(result), 'in_stroke': not warning,
                'stroke': [design.actuator_min, design.actuator_max], 'warning': warning}
        emit(args, data, ' '.join(f'{value:.9f}' for value in result))
        if warning and not args.json:
            print(f'orthoglide {args.command}: warning: {warning}', file=sys.stderr)
        return 0
    return handler


def _analyze(args: argparse.Namespace) -> int:
    _collect_vector(args)
    machine = machine_from_args(args)
    point = np.array(args.vector_values)
    indices = conditioning(point, machine.leg_length)
    data = {
        'p': _vector(point),
        'rho': _vector(inverse_kinematics(point, machine.leg_length)),
        'psi': _vector(indices.psi),
        'kappa': float(indices.kappa),
        'eta': _vector(indices.eta),
        'serial_margin': _vector(indices.serial_margin),
        'parallel_margin': float(indices.parallel_margin),
        'in_cube': bool(machine.workspace.contains(point)),
        'psi_in_bounds': bool(machine.psi_min <= indices.psi_min and indices.psi_max <= machine.psi_max),
    }
    text = '\n'.join([
        f'p              {_mm(point)}',
        f'rho            {_mm(np.array(data["rho"]))}',
        f'psi            {", ".join(f"{v:.4f}" for v in indices.psi)}  '
        f'(bounds [{machine.psi_min:.4g}, {machine.psi_max:.4g}])',
        f'kappa          {indices.kappa:.4f}',
        f'eta            {_mm(indices.eta)}',
        f'serial margin  {", ".join(f"{v:.4f}" for v in indices.serial_margin)}  (|eta_i| / L)',
        f'parallel margin {indices.parallel_margin:.4f}  (|det A| / L^3)',
        f'in cube        {"yes" if data["in_cube"] else "no"}',
    ])
    emit(args, data, text)
    return 0


def _workspace(args: argparse.Namespace) -> int:
    settings = settings_from_args(args)
    machine = MachineDescription.from_settings(settings)
    design = machine.workspace
    data = {
        'leg_length': machine.leg_length,
        'psi_bounds': [machine.psi_min, machine.psi_max],
        'cube_min': design.cube_min,
        'cube_max': design.cube_max,
        'side': design.side,
        'corners': [_vector(c) for c in design.corners],
        'actuator_min': design.actuator_min,
        'actuator_max': design.actuator_max,
        'diagonal_points': {
            'low': {'p': [design.cube_min] * 3, 'bound': design.low_corner_bound},
            'high': {'p': [design.cube_max] * 3, 'bound': design.high_corner_bound},
        },
        'worst_in_cube': {'psi_max': design.worst_psi_max, 'psi_min': design.worst_psi_min,
                          'kappa': design.worst_kappa},
        'plots': [],
    }
    if args.plot is not None:
        from orthoglide_ros.analysis.plots import plot_workspace  # matplotlib only when asked for
        limits = GuardLimits.from_settings(machine, settings.guard)
        data['plots'] = [str(p) for p in plot_workspace(machine, limits, Path(args.plot))]
    text = '\n'.join([
        design.summary(),
        f'cube corners   ({design.cube_min * 1e3:.3f}, ..) to ({design.cube_max * 1e3:.3f}, ..) mm on each axis',
        f'diagonal       psi reaches its bound ({design.low_corner_bound}) at '
        f'{_mm(np.full(3, design.cube_min))} and ({design.high_corner_bound}) at '
        f'{_mm(np.full(3, design.cube_max))}',
        f'in the cube    psi in [{design.worst_psi_min:.4f}, {design.worst_psi_max:.4f}], '
        f'kappa <= {design.worst_kappa:.4f}',
        f'actuators      rho in [{design.actuator_min * 1e3:.3f}, {design.actuator_max * 1e3:.3f}] mm',
    ] + [f'plot           {p}' for p in data['plots']])
    emit(args, data, text)
    return 0


def _mm(values: np.ndarray) -> str:
    return '(' + ', '.join(f'{v * 1e3:.3f}' for v in values) + ') mm'


def _add_vector(parser: argparse.ArgumentParser, name: str, components: tuple[str, str, str],
                help: str) -> None:
    """Three positional numbers collected into ``args.<name>`` (argparse cannot name nargs=3)."""
    for component in components:
        parser.add_argument(f'{name}_{component.lower()}', metavar=component, type=_finite, help=help)
    parser.set_defaults(vector=(name, [f'{name}_{c.lower()}' for c in components]))


def _collect_vector(args: argparse.Namespace) -> None:
    """Gather the three positional numbers into ``args.vector_values``."""
    _, fields = args.vector
    args.vector_values = [getattr(args, field) for field in fields]


def register(subparsers: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    """Add the kinematics subcommands to the ``orthoglide`` parser."""
    ik = subparsers.add_parser('ik', parents=[parent], help='tool point -> actuator positions',
                               description='Inverse kinematics (working mode): p (m) -> rho (m).')
    _add_vector(ik, 'point', ('X', 'Y', 'Z'), 'tool point coordinate, m')
    ik.set_defaults(handler=_mapping(inverse_kinematics, 'rho', result_is_rho=True))

    fk = subparsers.add_parser('fk', parents=[parent], help='actuator positions -> tool point',
                               description='Forward kinematics (assembly mode): rho (m) -> p (m).')
    _add_vector(fk, 'actuators', ('R1', 'R2', 'R3'), 'actuator position, m')
    fk.set_defaults(handler=_mapping(forward_kinematics, 'p', result_is_rho=False))

    analyze = subparsers.add_parser('analyze', parents=[parent], help='psi, kappa, singularity '
                                    'distances at a point',
                                    description='Kinetostatic indices at a tool point (m).')
    _add_vector(analyze, 'point', ('X', 'Y', 'Z'), 'tool point coordinate, m')
    analyze.set_defaults(handler=_analyze)

    workspace = subparsers.add_parser('workspace', parents=[parent], help='workspace cube, actuator '
                                      'ranges, plots', description='The workspace cube for L and '
                                      'the psi bounds (seed §3.3-3.4), actuator limits, plots.')
    workspace.add_argument('--plot', metavar='DIR', help='write PNG cross-sections to DIR')
    workspace.set_defaults(handler=_workspace)
