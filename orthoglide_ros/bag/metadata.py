"""What a recording holds besides the messages, and where it goes (pure; used by the recorder).

The bag carries the run's parameters in an MCAP metadata record named ``orthoglide`` (key
``parameters``: the flat {dotted name: value} map as JSON), and every part program run in an
``orthoglide_program`` record, so that ``orthoglide check`` needs nothing but the bag. The values are those every node of the run sees: the shipped
config/orthoglide.yaml, then the ``--params-file`` files the recorder was started with, then the
recorder's own declared values (which include ``-p`` overrides).

A bag made by ``orthoglide bag recover`` from a truncated one carries an ``orthoglide_recovery``
record (the source file and its truncation), so that the checker still reports the run as cut
off although the file itself is complete.
"""
from __future__ import annotations

import json
from datetime import datetime
from pathlib import Path
from typing import Any, Mapping, Sequence

from orthoglide_ros.core import params
from orthoglide_ros.core.errors import ConfigError
from orthoglide_ros.core.settings import read_parameter_file

METADATA_NAME = 'orthoglide'
PARAMETERS_KEY = 'parameters'
# One record per part-program job of the run ('orthoglide_program', then '.2', '.3', ...): the
# program's name, text and everything it was interpreted with (program_job of the trajectory
# node, docs/interfaces.md), so that the checker can compare the run with the program.
PROGRAM_METADATA = 'orthoglide_program'

RECOVERY_NAME = 'orthoglide_recovery'


def bag_path(output: str, directory: str, prefix: str, now: datetime, part: int = 0) -> Path:
    """Where a recording (``part`` 0) or its ``part``-th split goes.

    ``output`` if given (as is for part 0, so that an existing file is refused rather than
    renamed; ``<stem>_<part>.mcap`` beside it for a split), else
    ``<directory>/<prefix>_<YYYYmmdd_HHMMSS>.mcap``; a split or a generated name is never an
    existing file (``_1``, ``_2``, ... appended)."""
    if output and not part:
        return Path(output)
    if output:
        folder, stem, serial = Path(output).parent, Path(output).stem, part
    else:
        folder, stem, serial = Path(directory), f'{prefix}_{now.strftime("%Y%m%d_%H%M%S")}', 0
    candidate = folder / (f'{stem}_{serial}.mcap' if serial else f'{stem}.mcap')
    while candidate.exists():
        serial += 1
        candidate = folder / f'{stem}_{serial}.mcap'
    return candidate


def parameter_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file FILE`` arguments inside ``--ros-args`` sections of a command line."""
    files, in_ros_args = [], False
    for index, token in enumerate(argv):
        if token == '--ros-args':
            in_ros_args = True
        elif token == '--':
            in_ros_args = False
        elif in_ros_args and token == '--params-file' and index + 1 < len(argv):
            files.append(argv[index + 1])
    return files


def run_parameters(shipped: Mapping[str, Any], files: Sequence[str], declared: Mapping[str, Any],
                   node_name: str) -> dict[str, params.ParameterValue]:
    """The run's parameter values: shipped, then each parameter file, then the declared values."""
    values = dict(shipped)
    for path in files:
        values.update(read_parameter_file(path, node_name))
    values.update(declared)
    return params.validate_values(values, params.ALL, 'run parameters')


def run_metadata(parameters: Mapping[str, Any], node: str) -> dict[str, str]:
    """The ``orthoglide`` metadata record: the parameters as JSON and the recording node."""
    return {PARAMETERS_KEY: json.dumps(dict(parameters), sort_keys=True), 'node': node}


def parameters_from_metadata(metadata: Mapping[str, Mapping[str, str]]) -> dict[str, Any] | None:
    """The parameters stored by :func:`run_metadata`; None when the bag has no such record."""
    record = metadata.get(METADATA_NAME)
    if record is None or PARAMETERS_KEY not in record:
        return None
    try:
        values = json.loads(record[PARAMETERS_KEY])
    except json.JSONDecodeError as error:
        raise ConfigError(f'the bag\'s {METADATA_NAME} record holds invalid JSON ({error})') from None
    if not isinstance(values, dict):
        raise ConfigError(f'the bag\'s {METADATA_NAME} record holds no parameter map')
    return values


def program_record_name(number: int) -> str:
    """The metadata record name of the ``number``-th job of a bag (1-based)."""
    return PROGRAM_METADATA if number == 1 else f'{PROGRAM_METADATA}.{number}'


def programs_from_metadata(metadata: Mapping[str, Mapping[str, str]]) -> list[dict[str, str]]:
    """The job records of a bag in the order they were run."""
    records = []
    number = 1
    while (record := metadata.get(program_record_name(number))) is not None:
        records.append(dict(record))
        number += 1
    return records

def recovery_metadata(source: str, truncation: str) -> dict[str, str]:
    """The ``orthoglide_recovery`` record: the bag it was recovered from and that bag's truncation."""
    return {'source': source, 'truncation': truncation}


def recovered_truncation(metadata: Mapping[str, Mapping[str, str]]) -> str:
    """The truncation of the bag this one was recovered from; '' for a bag never cut off."""
    return metadata.get(RECOVERY_NAME, {}).get('truncation', '')
