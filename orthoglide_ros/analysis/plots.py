"""Workspace plots (PNG): psi_max, psi_min and kappa over cross-sections, with the cube drawn.

In the spirit of the seed's figures 3-4: each figure shows three sections z = const (the cube's
bottom, the isotropic point, the cube's top) over a region larger than the cube, the psi bounds
as contour lines and the cube as a square; a fourth figure shows the indices along the (1,1,1)
diagonal, where the cube's corners Q1 and Q2 sit at the bounds.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from orthoglide_ros.safety.rules import GuardLimits  # noqa: E402
from orthoglide_ros.core.kinematics import conditioning  # noqa: E402
from orthoglide_ros.core.machine import MachineDescription  # noqa: E402

_RESOLUTION = 241


def _indices_on_plane(machine: MachineDescription, z: float, extent: float
                      ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """psi_max, psi_min, kappa on a square grid of the plane z = const; NaN where unreachable."""
    axis = np.linspace(-extent, extent, _RESOLUTION)
    x, y = np.meshgrid(axis, axis, indexing='xy')
    points = np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=1)
    L = machine.leg_length
    reachable = np.all(
        L ** 2 - np.stack([points[:, 1] ** 2 + points[:, 2] ** 2, points[:, 0] ** 2 + points[:, 2] ** 2,
                           points[:, 0] ** 2 + points[:, 1] ** 2], axis=1) > 1e-9 * L ** 2, axis=1)
    values = {name: np.full(x.size, np.nan) for name in ('psi_max', 'psi_min', 'kappa')}
    indices = conditioning(points[reachable], L)
    values['psi_max'][reachable] = indices.psi_max
    values['psi_min'][reachable] = indices.psi_min
    values['kappa'][reachable] = indices.kappa
    return axis, {name: v.reshape(x.shape) for name, v in values.items()}


def plot_workspace(machine: MachineDescription, limits: GuardLimits, directory: Path) -> list[Path]:
    """Write the four workspace figures into ``directory``; returns their paths."""
    directory.mkdir(parents=True, exist_ok=True)
    design = machine.workspace
    extent = 0.65 * machine.leg_length
    sections = (design.cube_min, 0.0, design.cube_max)
    planes = [_indices_on_plane(machine, z, extent) for z in sections]
    scale = 1e3   # plot in mm
    written = []
    figures = (
        ('psi_max', 'largest velocity amplification $\\psi_{max}$', (1.0, 2 * machine.psi_max),
         [limits.slow_psi_max, machine.psi_max]),
        ('psi_min', 'smallest velocity amplification $\\psi_{min}$', (machine.psi_min / 2, 1.0),
         [machine.psi_min, limits.slow_psi_min]),
        ('kappa', 'condition number $\\kappa$', (1.0, 2 * limits.halt_kappa),
         [limits.slow_kappa, limits.halt_kappa]),
    )
    for name, title, value_range, levels in figures:
        figure, axes = plt.subplots(1, 3, figsize=(15, 5), constrained_layout=True)
        for ax, z, (axis, values) in zip(axes, sections, planes):
            image = ax.pcolormesh(axis * scale, axis * scale, values[name], shading='auto',
                                  vmin=value_range[0], vmax=value_range[1], cmap='viridis')
            contours = ax.contour(axis * scale, axis * scale, values[name], levels=sorted(levels),
                                  colors=['white', 'red'], linewidths=1.2)
            ax.clabel(contours, fmt='%.3g', fontsize=8)
            a, b = design.cube_min * scale, design.cube_max * scale
            ax.plot([a, b, b, a, a], [a, a, b, b, a], 'k--', linewidth=1.5, label='workspace cube')
            ax.plot(0, 0, 'k+', markersize=10)
            ax.set_title(f'z = {z * scale:.1f} mm')
            ax.set_xlabel('x [mm]')
            ax.set_ylabel('y [mm]')
            ax.set_aspect('equal')
        axes[0].legend(loc='lower left', fontsize=8)
        figure.colorbar(image, ax=axes, shrink=0.8, label=name)
        figure.suptitle(f'Orthoglide {title}, L = {machine.leg_length * scale:.2f} mm, '
                        f'cube side {design.side * scale:.1f} mm')
        path = directory / f'workspace_{name}.png'
        figure.savefig(path, dpi=90)
        plt.close(figure)
        written.append(path)

    t = np.linspace(-0.7 * machine.leg_length, 0.7 * machine.leg_length, 1401)
    t = t[2 * t ** 2 < machine.leg_length ** 2 * 0.999]
    indices = conditioning(np.stack([t, t, t], axis=1), machine.leg_length)
    figure, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    ax.semilogy(t * scale, indices.psi_max, label='$\\psi_{max}$')
    ax.semilogy(t * scale, indices.psi_min, label='$\\psi_{min}$')
    ax.semilogy(t * scale, indices.kappa, label='$\\kappa$')
    for bound in (machine.psi_min, machine.psi_max):
        ax.axhline(bound, color='gray', linestyle=':')
    ax.axvspan(design.cube_min * scale, design.cube_max * scale, color='green', alpha=0.1,
               label='workspace cube')
    ax.set_xlabel('t [mm], point (t, t, t)')
    ax.set_ylim(0.1, 30)
    ax.set_title('Indices along the (1,1,1) diagonal: Q1 and Q2 sit at the psi bounds')
    ax.legend()
    path = directory / 'workspace_diagonal.png'
    figure.savefig(path, dpi=90)
    plt.close(figure)
    written.append(path)
    return written
