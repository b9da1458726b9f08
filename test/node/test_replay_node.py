"""replay_node and ``orthoglide replay`` as real processes over DDS: recorded bytes come back on
their topics with their timing (scaled by --rate), --topics, --remap, --clock, start paused with
~/pause and ~/resume, exit at the end; a bad bag exits 2."""
from __future__ import annotations

import time
from pathlib import Path

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from orthoglide_ros.bag import BagWriter
from orthoglide_ros.bag.definitions import full_definition
from orthoglide_ros.bag.qos import QosProfile
from support.ros import wait_until
from support.synthetic import STORE, serialize

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
START_NS = 1_700_000_000_000_000_000


def float_bag(path: Path) -> Path:
    """/speed_scale: 5 values 0.5 s apart; /other: 20 values 0.1 s apart (2 s of bag time)."""
    with BagWriter(path) as writer:
        scale = writer.add_channel('/speed_scale', 'std_msgs/msg/Float64', full_definition('std_msgs/msg/Float64'),
                                   [QosProfile(depth=10)])
        other = writer.add_channel('/other', 'std_msgs/msg/Float64', full_definition('std_msgs/msg/Float64'),
                                   [QosProfile(depth=10)])
        for index in range(21):
            t = START_NS + index * 100_000_000
            if index % 5 == 0:
                writer.write(scale.id, t, serialize(STORE.types['std_msgs/msg/Float64'](data=index / 20),
                                                    'std_msgs/msg/Float64'))
            if index < 20:
                writer.write(other.id, t + 1, serialize(STORE.types['std_msgs/msg/Float64'](data=-index),
                                                        'std_msgs/msg/Float64'))
    return path


def arrivals(ros_client, topic: str):
    stamped = []
    ros_client.node.create_subscription(Float64, topic, lambda m: stamped.append((time.monotonic(), m.data)), QOS)
    return stamped


def replay(launcher, bag: Path, *parameters: str):
    arguments = ['-p', f'replay.bag:={bag}', '-p', 'replay.delay:=0.0', '-p', 'replay.start_paused:=true']
    for parameter in parameters:
        arguments += ['-p', parameter]
    return launcher.start('replay_node', ros_args=arguments)


@pytest.mark.parametrize('rate, span', [(1.0, (1.7, 6.0)), (4.0, (0.3, 0.9))])
def test_replay_keeps_timing_scaled_by_rate(launcher, ros_client, tmp_path: Path, rate: float, span) -> None:
    bag = float_bag(tmp_path / 'floats.mcap')
    received = arrivals(ros_client, 'speed_scale')
    node = replay(launcher, bag, f'replay.rate:={rate}')
    wait_until(lambda: ros_client.node.count_publishers('/speed_scale') >= 1, 30.0, 'the replay publisher')
    wait_until(lambda: ros_client.node.count_subscribers('/speed_scale') >= 1, 30.0, 'the test subscription')
    assert received == []          # paused: nothing yet
    assert ros_client.call(Trigger, '/replay/resume', Trigger.Request()).success
    wait_until(lambda: len(received) == 5, 30.0, 'all five messages')
    assert [value for _, value in received] == [0.0, 0.25, 0.5, 0.75, 1.0]
    elapsed = received[-1][0] - received[0][0]      # 2 s of bag time
    assert span[0] <= elapsed <= span[1], elapsed
    wait_until(lambda: not node.alive(), 30.0, 'replay to exit at the end')
    assert node.process.returncode == 0


def test_topics_remap_clock_and_pause(launcher, ros_client, tmp_path: Path) -> None:
    bag = float_bag(tmp_path / 'floats.mcap')
    remapped = arrivals(ros_client, '/renamed')
    clock: list[Clock] = []
    ros_client.node.create_subscription(Clock, '/clock', clock.append, 10)
    node = replay(launcher, bag, "replay.topics:='other'", "replay.remap:='/other:=/renamed'", 'replay.clock:=true')
    wait_until(lambda: ros_client.node.count_publishers('/renamed') >= 1, 30.0, 'the remapped publisher')
    assert ros_client.node.count_publishers('/speed_scale') == 0 and ros_client.node.count_publishers('/other') == 0
    wait_until(lambda: ros_client.node.count_subscribers('/renamed') >= 1, 30.0, 'the test subscription')
    assert not ros_client.call(Trigger, '/replay/pause', Trigger.Request()).success   # already paused
    assert ros_client.call(Trigger, '/replay/resume', Trigger.Request()).success
    wait_until(lambda: len(remapped) >= 3, 30.0, 'the first remapped messages')
    assert ros_client.call(Trigger, '/replay/pause', Trigger.Request()).success
    assert ros_client.call(Trigger, '/replay/resume', Trigger.Request()).success
    wait_until(lambda: len(remapped) == 20, 30.0, 'all remapped messages')
    assert [value for _, value in remapped] == [-float(i) for i in range(20)]
    wait_until(lambda: clock, 30.0, 'a /clock message')
    seconds = [c.clock.sec + c.clock.nanosec * 1e-9 for c in clock]
    assert all(START_NS * 1e-9 - 0.01 <= s <= START_NS * 1e-9 + 2.1 for s in seconds)
    assert seconds == sorted(seconds)
    wait_until(lambda: not node.alive(), 30.0, 'replay to exit at the end')


def test_orthoglide_replay_cli_plays_the_bag(launcher, ros_client, tmp_path: Path) -> None:
    bag = float_bag(tmp_path / 'floats.mcap')
    received = arrivals(ros_client, 'speed_scale')
    process = launcher.start('orthoglide', 'replay', str(bag), '--topics', 'speed_scale', '--rate', '2',
                             '--paused', '--delay', '0')
    wait_until(lambda: ros_client.node.count_publishers('/speed_scale') >= 1, 30.0, 'the replay publisher')
    wait_until(lambda: ros_client.node.count_subscribers('/speed_scale') >= 1, 30.0, 'the test subscription')
    assert ros_client.call(Trigger, '/replay/resume', Trigger.Request()).success
    wait_until(lambda: len(received) == 5, 60.0, 'the replayed messages')
    wait_until(lambda: not process.alive(), 30.0, 'orthoglide replay to exit')
    assert process.process.returncode == 0


@pytest.mark.parametrize('content, message', [(b'not a bag', 'not an MCAP file'), (None, 'no topic')])
def test_bad_input_exits_2(launcher, tmp_path: Path, content: bytes | None, message: str) -> None:
    bag = tmp_path / 'input.mcap'
    if content is None:
        float_bag(bag)
        node = replay(launcher, bag, "replay.topics:='missing'")
    else:
        bag.write_bytes(content)
        node = replay(launcher, bag)
    wait_until(lambda: not node.alive(), 60.0, 'replay to exit')
    assert node.process.returncode == 2
    assert message in node.output() and 'Traceback' not in node.output()
