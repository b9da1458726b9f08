"""Where the installed package keeps its shared files (config/, launch/, programs/).

Under colcon, ``share/orthoglide_ros`` is found through the ament index on AMENT_PREFIX_PATH.
A pip install writes the same index marker into the virtual environment, but nothing sets
AMENT_PREFIX_PATH there, so the environment's own prefix is searched too.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE = 'orthoglide_ros'


def _prefixes() -> list[Path]:
    """Ament prefixes to search: AMENT_PREFIX_PATH first, then this interpreter's prefix."""
    listed = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return listed + [Path(sys.prefix)]


def share_directory() -> Path:
    """share/orthoglide_ros of the installed package; the clone itself when imported from one."""
    source_tree = Path(__file__).resolve().parents[2]     # core/ -> orthoglide_ros/ -> clone
    if (source_tree / 'package.xml').is_file():
        return source_tree
    return package_share_directory(PACKAGE)


def package_share_directory(package: str) -> Path:
    """share/<package> of an installed ROS package (e.g. its msg/*.msg files).

    Searched like :func:`share_directory`: the ament index marker on AMENT_PREFIX_PATH, then
    this interpreter's prefix, so that pip-installed message packages are found with nothing
    sourced. Raises FileNotFoundError naming the package.
    """
    for prefix in _prefixes():
        marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
        if marker.is_file():
            return prefix / 'share' / package
    raise FileNotFoundError(f'ROS package {package!r} is not installed (no ament index marker '
                            f'under {[str(p) for p in _prefixes()]})')


def default_config_path() -> Path:
    """The shipped machine description, config/orthoglide.yaml."""
    return share_directory() / 'config' / 'orthoglide.yaml'


def demo_program_path() -> Path:
    """The shipped demo part program, programs/demo.ngc (the pocket job as G-code)."""
    return share_directory() / 'programs' / 'demo.ngc'


def ensure_ament_prefix_path() -> None:
    """Add this interpreter's prefix to AMENT_PREFIX_PATH, for ament_index_python users.

    Called by the entry points, so that ``ament_index_python.get_package_share_directory``
    finds this package in a plain virtual environment with nothing sourced.
    """
    listed = os.environ.get('AMENT_PREFIX_PATH', '')
    if sys.prefix not in listed.split(os.pathsep):
        os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join(p for p in (listed, sys.prefix) if p)


def dds_profile_path(name: str) -> Path:
    """A shipped Fast DDS participant profile, config/<name> (see core/dds.py)."""
    return share_directory() / 'config' / name


def foxglove_layout_path() -> Path:
    """The shipped Foxglove layout (3D scene, actuator plots, diagnostics, state transitions)."""
    return share_directory() / 'config' / 'foxglove_layout.json'
