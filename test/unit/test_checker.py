"""The offline checker on synthetic bags (written with our writer from the pure core's kinematics):
one clean run, and runs with one known violation each -> which check, when, by how much; the
CLI's exit codes, --json and --report."""
from __future__ import annotations

import json
import subprocess
import sys
from io import StringIO
from pathlib import Path

import numpy as np
import pytest

from orthoglide_ros.bag import BagReader, BagWriter
from orthoglide_ros.bag.definitions import full_definition
from orthoglide_ros.bag.metadata import METADATA_NAME, run_metadata
from orthoglide_ros.bag.qos import QosProfile
from orthoglide_ros.analysis.checker import CheckReport, check_run, programmed_polyline
from orthoglide_ros.cli import main
from orthoglide_ros.cli.bag import ProgressBar
from orthoglide_ros.analysis.run_data import load_run
from orthoglide_ros.core.settings import load_parameters
from support.synthetic import RunSpec, serialize, STORE, with_changes, write_run

ORTHOGLIDE = Path(sys.executable).parent / 'orthoglide'


def check(path: Path) -> CheckReport:
    with BagReader(path) as reader:
        return check_run(load_run(reader))


def result(report: CheckReport, name: str):
    return next(c for c in report.checks if c.name == name)


@pytest.fixture(scope='module')
def clean_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_run(tmp_path_factory.mktemp('clean') / 'clean.mcap')


def test_clean_run_passes_every_check(clean_bag: Path) -> None:
    report = check(clean_bag)
    assert report.passed, report.table()
    not_checked = {c.name for c in report.checks if c.passed is None}
    assert not_checked == set(), not_checked
    velocity = result(report, 'actuator velocity (joint_command)')
    assert 0.1 < velocity.value < 1.2 and velocity.limit == 1.2
    assert result(report, 'following error').value == pytest.approx(0.44, abs=0.05)   # 2 ms lag, mm
    assert result(report, 'setpoint latency').value == pytest.approx(50.0, abs=5.0)   # ms
    assert result(report, 'joint_states rate').value == pytest.approx(500.0, rel=0.01)


FAST = with_changes(moves=(((0.0, 0.0, 0.0), (0.05, 0.0, 0.0), 0.05),))


@pytest.mark.parametrize('spec, failing, when, value', [
    # 50 mm in 50 ms: peak speed 35/16 * 1 m/s on actuator_x, from about t = 0.2 s
    (FAST, 'actuator velocity (joint_command)', (0.2, 0.26), (1.2, 2.3)),
    (FAST, 'actuator acceleration (joint_command)', (0.2, 0.26), (17.0, 200.0)),
    (FAST, 'feed speed', (0.2, 0.26), (2.0, 2.3)),
    (with_changes(following_offset=0.005), 'following error', (0.15, 0.7), (5.0, 5.5)),
    (with_changes(bend=0.001), 'straightness', (0.2, 0.7), (99_000, 101_000)),  # % of 1 um
    (with_changes(dropped_chunk=8), 'stream continuity (joint_command)', (0.2, 0.4), None),
    (with_changes(late_chunk=3), 'late chunks (joint_command)', (0.2, 0.3), (5.1, 5.3)),
    (with_changes(late_samples_at=0.4), 'driver late samples', (0.5, 0.71), (3, 3)),
    (with_changes(fault_at=0.5), 'faults', (0.5, 0.81), None),
    (with_changes(moves=(((0.0, 0.0, 0.0), (0.0, 0.0, 0.12), 0.6),)), 'workspace (commanded)', (0.3, 0.8),
     (26.0, 26.5)),
    (with_changes(parameters={'limits.max_actuator_velocity': [0.1, 0.1, 0.1]}),
     'actuator velocity (joint_command)', (0.2, 1.4), (0.1, 0.3)),
])
def test_a_known_violation_fails_with_which_when_and_how_much(tmp_path: Path, spec: RunSpec, failing: str,
                                                              when: tuple, value: tuple | None) -> None:
    report = check(write_run(tmp_path / 'run.mcap', spec))
    assert not report.passed
    broken = result(report, failing)
    assert broken.passed is False, report.table()
    assert when[0] <= broken.when <= when[1], broken
    if value is not None:
        assert value[0] <= broken.value <= value[1], broken
        assert broken.value > broken.limit or failing.startswith('workspace')
    assert broken.violations >= 1
    assert failing in report.table().splitlines()[-1]


def test_only_the_injected_violation_fails(tmp_path: Path) -> None:
    """An actuator offset is a following error and moves the tool point off the path; nothing else."""
    report = check(write_run(tmp_path / 'run.mcap', with_changes(following_offset=0.005)))
    assert [c.name for c in report.failures] == ['following error', 'contour error']
    assert result(report, 'contour error').value > 1.0


def test_cli_exit_codes_and_json(clean_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(['check', str(clean_bag)]) == 0
    assert 'result: PASS' in capsys.readouterr().out
    assert main(['check', str(clean_bag), '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['passed'] is True and data['complete'] is True
    assert {t['topic'] for t in data['topics']} >= {'/joint_states', '/joint_command'}
    assert all(c['status'] in ('pass', 'n/a') for c in data['checks'])
    failing = write_run(tmp_path / 'bad.mcap', with_changes(fault_at=0.5))
    assert main(['check', str(failing), '--json']) == 1
    data = json.loads(capsys.readouterr().out)
    fault = next(c for c in data['checks'] if c['name'] == 'faults')
    assert fault['status'] == 'FAIL' and 'kappa 7.9 > 7.5' in fault['detail']
    assert any(e['reason'] == 'kappa 7.9 > 7.5' for e in data['events'])


def unknown_schema_bag(path: Path) -> Path:
    with BagWriter(path) as writer:
        channel = writer.add_channel('/joint_states', 'std_msgs/msg/Float64', full_definition('std_msgs/msg/Float64'))
        writer.write(channel.id, 1, serialize(STORE.types['std_msgs/msg/Float64'](data=1.0), 'std_msgs/msg/Float64'))
    return path


@pytest.mark.parametrize('make, message', [
    (lambda p: p.write_text('not a bag'), 'not an MCAP file'),
    (lambda p: p.write_bytes(b''), 'empty'),
    (lambda p: p.write_bytes(b'\x89MCAP0\r\n\x01'), 'truncated'),
    (unknown_schema_bag, 'expects sensor_msgs/msg/JointState'),
])
def test_unreadable_input_exits_2_with_one_line(tmp_path: Path, make, message: str) -> None:
    path = tmp_path / 'input.mcap'
    make(path)
    completed = subprocess.run([str(ORTHOGLIDE), 'check', str(path)], capture_output=True, text=True,
                               timeout=120)
    assert completed.returncode == 2, completed
    assert completed.stdout == ''
    assert len(completed.stderr.strip().splitlines()) == 1 and message in completed.stderr
    assert 'Traceback' not in completed.stderr


def test_a_bag_without_machine_description_needs_config(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / 'bare.mcap'
    with BagWriter(path) as writer:
        channel = writer.add_channel('/speed_scale', 'std_msgs/msg/Float64', full_definition('std_msgs/msg/Float64'))
        writer.write(channel.id, 1, serialize(STORE.types['std_msgs/msg/Float64'](data=1.0), 'std_msgs/msg/Float64'))
    assert main(['check', str(path)]) == 2
    assert 'no machine description' in capsys.readouterr().err
    assert main(['check', str(path), '--L', '0.3']) == 0


def test_truncated_bag_is_checked_and_reported(clean_bag: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture) -> None:
    data = clean_bag.read_bytes()
    spec = with_changes()
    path = tmp_path / 'cut.mcap'
    # a bag of many chunks, cut inside its last one (as SIGKILL leaves it)
    big = write_run(tmp_path / 'big.mcap', spec, repeat=3)
    del data
    content = big.read_bytes()
    with BagReader(big) as reader:
        total = reader.info.message_count
    path.write_bytes(content[:len(content) * 2 // 3])
    assert main(['check', str(path), '--json']) == 1
    report = json.loads(capsys.readouterr().out)
    assert report['complete'] is False and 'truncated at byte' in report['truncation']
    complete = next(c for c in report['checks'] if c['name'] == 'bag complete')
    assert complete['status'] == 'FAIL'
    counted = sum(t['count'] for t in report['topics'])
    assert 0 < counted < total


def test_report_writes_markdown_and_plots(clean_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    directory = tmp_path / 'report'
    assert main(['check', str(clean_bag), '--report', str(directory)]) == 0
    assert 'report.md' in capsys.readouterr().out
    markdown = (directory / 'report.md').read_text()
    assert '**Result: PASS**' in markdown and '| pass | following error |' in markdown
    for name in ('actuators.png', 'tool_path.png', 'conditioning.png', 'errors.png'):
        png = directory / name
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 10_000
        assert f']({name})' in markdown


def test_progress_bar_draws_to_100_percent() -> None:
    stream = StringIO()
    bar = ProgressBar(stream, 'checking x', width=10)
    for fraction in (0.0, 0.004, 0.5, 0.5, 1.0):
        bar(fraction)
    text = stream.getvalue()
    assert text.count('\r') == 3 and text.endswith('[##########] 100%\n')
    assert '[#####.....]  50%' in text


def test_a_motion_stopping_inside_a_path_is_checked_against_that_path() -> None:
    """The path engine stops at a path's sharp corners: each rest-to-rest piece is checked
    against the path between the vertices it joins (the first from where it started); a motion
    ending elsewhere is a setpoint line."""
    square = np.array([[0.01, 0, 0], [0.01, 0.01, 0], [0, 0.01, 0], [0, 0, 0.0]])
    paths = [(100, square)]
    origin = np.array([0.0, 0.0, 0.0])
    first = programmed_polyline(paths, 200, origin, square[1])
    assert np.array_equal(first, np.vstack([origin, square[:2]]))
    middle = programmed_polyline(paths, 300, square[1], square[2])
    assert np.array_equal(middle, square[1:3])
    assert np.array_equal(programmed_polyline(paths, 300, square[2], square[3]), square[2:])
    off = np.array([0.005, 0.005, 0.0])
    assert np.array_equal(programmed_polyline(paths, 300, square[1], off), np.stack([square[1], off]))
    assert np.array_equal(programmed_polyline(paths, 50, origin, square[1]),
                          np.stack([origin, square[1]]))      # the path came after it began


def test_a_path_counts_from_when_it_was_sent(tmp_path: Path) -> None:
    """The recorder may hear a Path after the trajectory node has started on it: the path's
    time is its DDS source time (the bag's publish time) when that is earlier, else the log
    time (a publish time of 0: none recorded)."""
    types = STORE.types
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id='orthoglide_base')
    pose = types['geometry_msgs/msg/PoseStamped'](header=header, pose=types['geometry_msgs/msg/Pose'](
        position=types['geometry_msgs/msg/Point'](x=0.01, y=0.0, z=0.0),
        orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)))
    data = serialize(types['nav_msgs/msg/Path'](header=header, poses=[pose]), 'nav_msgs/msg/Path')
    path = tmp_path / 'paths.mcap'
    with BagWriter(path, chunk_interval=3600.0) as writer:
        writer.add_metadata(METADATA_NAME, run_metadata(dict(load_parameters()), '/recorder'))
        channel = writer.add_channel('/path', 'nav_msgs/msg/Path', full_definition('nav_msgs/msg/Path'),
                                     [QosProfile(depth=10)]).id
        writer.write(channel, 2_000_000_000, data, 1_987_000_000)    # heard 13 ms late
        writer.write(channel, 3_000_000_000, data, 0)
    with BagReader(path) as reader:
        run = load_run(reader)
    assert [time for time, _ in run.paths] == [1_987_000_000, 3_000_000_000]
    assert np.allclose(run.paths[0][1], [[0.01, 0.0, 0.0]])


def test_bag_paths_of_a_recording_and_its_splits(tmp_path: Path) -> None:
    from datetime import datetime
    from orthoglide_ros.bag.metadata import bag_path
    now = datetime(2026, 12, 23, 22, 58, 1)
    named = tmp_path / 'job.mcap'
    named.write_bytes(b'')
    assert bag_path(str(named), '', '', now) == named          # refused later, never renamed
    assert bag_path(str(named), '', '', now, part=1) == tmp_path / 'job_1.mcap'
    (tmp_path / 'job_1.mcap').write_bytes(b'')
    assert bag_path(str(named), '', '', now, part=1) == tmp_path / 'job_2.mcap'
    first = bag_path('', str(tmp_path), 'run', now)
    assert first == tmp_path / 'run_20261223_225801.mcap'
    first.write_bytes(b'')
    assert bag_path('', str(tmp_path), 'run', now, part=1) == tmp_path / 'run_20261223_225801_1.mcap'
