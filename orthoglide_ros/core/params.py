"""The parameter schema: every parameter's name, type, unit, bounds and description, once.

The values live in config/orthoglide.yaml (a ROS parameter file, ``/**: ros__parameters:``);
this module says what each value means and which values are valid. The same specs generate the
typed settings and feed the loader of parameter files (:mod:`orthoglide_ros.core.settings`) and
every node's ``declare_parameter`` with a descriptor (:mod:`orthoglide_ros.nodes.common`), so a
name or a bound is written down in one place only. Nested YAML maps become dotted ROS names
(``machine: {leg_length: ...}`` is ``machine.leg_length``), and ``group.key`` is read in code
as ``settings.group.key``.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from orthoglide_ros.core.errors import ConfigError

ParameterValue = bool | int | float | str | list[float] | list[str]


class Kind(enum.Enum):
    """ROS parameter types used here."""

    BOOL = 'bool'
    INTEGER = 'integer'
    DOUBLE = 'double'
    STRING = 'string'
    DOUBLE_ARRAY = 'double_array'
    STRING_ARRAY = 'string_array'


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: its dotted name, type, bounds and meaning.

    ``minimum``/``maximum`` bound numbers and every element of a number array;
    ``above`` makes the lower bound strict (e.g. a limit must be > 0).
    """

    name: str
    kind: Kind
    description: str
    unit: str = ''
    minimum: float | None = None
    maximum: float | None = None
    above: bool = False
    length: int | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False

    def validate(self, value: Any) -> ParameterValue:
        """Return ``value`` converted to this spec's type, or raise ConfigError naming the key."""
        if self.kind in (Kind.DOUBLE_ARRAY, Kind.STRING_ARRAY):
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f'{self.name}: expected a list, got {value!r}')
            if self.length is not None and len(value) != self.length:
                raise ConfigError(f'{self.name}: expected {self.length} values, got {len(value)}')
            scalar = Kind.DOUBLE if self.kind is Kind.DOUBLE_ARRAY else Kind.STRING
            return [self._validate_scalar(scalar, item) for item in value]
        return self._validate_scalar(self.kind, value)

    def _validate_scalar(self, kind: Kind, value: Any) -> bool | int | float | str:
        if kind is Kind.BOOL:
            if not isinstance(value, bool):
                raise ConfigError(f'{self.name}: expected true or false, got {value!r}')
            return value
        if kind is Kind.STRING:
            if not isinstance(value, str):
                raise ConfigError(f'{self.name}: expected a string, got {value!r}')
            if self.choices is not None and value not in self.choices:
                raise ConfigError(f'{self.name}: {value!r} is not one of {", ".join(self.choices)}')
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{self.name}: expected a number, got {value!r}')
        if kind is Kind.INTEGER and not isinstance(value, int):
            raise ConfigError(f'{self.name}: expected an integer, got {value!r}')
        if not math.isfinite(value):
            raise ConfigError(f'{self.name}: {value} is not a finite number')
        if self.minimum is not None:
            if self.above and not value > self.minimum:
                raise ConfigError(f'{self.name}: {value} must be greater than {self.minimum}{self._unit()}')
            if not self.above and value < self.minimum:
                raise ConfigError(f'{self.name}: {value} must be at least {self.minimum}{self._unit()}')
        if self.maximum is not None and value > self.maximum:
            raise ConfigError(f'{self.name}: {value} must be at most {self.maximum}{self._unit()}')
        return int(value) if kind is Kind.INTEGER else float(value)

    def _unit(self) -> str:
        return f' {self.unit}' if self.unit else ''

    def describe(self) -> str:
        """One line for a parameter descriptor: meaning, unit and bounds."""
        bounds = []
        if self.minimum is not None:
            bounds.append(f'{">" if self.above else ">="} {self.minimum:g}')
        if self.maximum is not None:
            bounds.append(f'<= {self.maximum:g}')
        if self.choices:
            bounds.append('one of ' + ', '.join(self.choices))
        unit = f' [{self.unit}]' if self.unit else ''
        return self.description + unit + (f' ({", ".join(bounds)})' if bounds else '')


def _actuator_limit(name: str, what: str, unit: str) -> ParameterSpec:
    return ParameterSpec(name, Kind.DOUBLE_ARRAY, f'Largest {what} of actuators 1, 2, 3',
                         unit, minimum=0.0, above=True, length=3)


def _feed_limit(name: str, what: str, unit: str) -> ParameterSpec:
    return ParameterSpec(name, Kind.DOUBLE, f'Largest Cartesian tool {what} (a cap on top of the '
                         'actuator limits)', unit, minimum=0.0, above=True)


# --- the machine description: read by every node and tool -------------------------------------
def _realtime_priority(node: str) -> ParameterSpec:
    return ParameterSpec(f'{node}.realtime_priority', Kind.INTEGER, 'SCHED_FIFO priority of the '
                         'node\'s Python threads, its DDS threads one above (0: normal '
                         'scheduling). The motion chain '
                         'runs above user tools and the recorder, as a CNC servo thread does; '
                         'without the privilege (root, CAP_SYS_NICE or an rtprio limit) the node '
                         'warns and runs normally', minimum=0, maximum=98, read_only=True)


MACHINE: tuple[ParameterSpec, ...] = (
    ParameterSpec('machine.leg_length', Kind.DOUBLE, 'Length L of the parallelogram legs B_iC_i',
                  'm', minimum=0.0, above=True, read_only=True),
    ParameterSpec('machine.psi_min', Kind.DOUBLE, 'Lowest velocity amplification factor allowed '
                  'in the workspace (seed §3.3)', minimum=0.0, above=True, maximum=1.0,
                  read_only=True),
    ParameterSpec('machine.psi_max', Kind.DOUBLE, 'Highest velocity amplification factor allowed '
                  'in the workspace (seed §3.3)', minimum=1.0, read_only=True),
    ParameterSpec('machine.frame_id', Kind.STRING, 'Frame of every Cartesian message: origin at '
                  'the isotropic point, axes along the actuators', read_only=True),
    _actuator_limit('limits.max_actuator_velocity', 'slider speed', 'm/s'),
    _actuator_limit('limits.max_actuator_acceleration', 'slider acceleration', 'm/s^2'),
    _actuator_limit('limits.max_actuator_jerk', 'slider jerk', 'm/s^3'),
    _feed_limit('limits.max_feed_velocity', 'speed', 'm/s'),
    _feed_limit('limits.max_feed_acceleration', 'acceleration', 'm/s^2'),
    _feed_limit('limits.max_feed_jerk', 'jerk', 'm/s^3'),
)

# --- node groups: each node declares MACHINE plus its own group --------------------------------
TRAJECTORY: tuple[ParameterSpec, ...] = (
    _realtime_priority('trajectory'),
    ParameterSpec('trajectory.sample_period', Kind.DOUBLE, 'Time between two samples of '
                  'cartesian_reference', 's', minimum=0.0001, maximum=0.1, read_only=True),
    ParameterSpec('trajectory.chunk_duration', Kind.DOUBLE, 'Time covered by one published '
                  'chunk (rounded to whole samples)', 's', minimum=0.0, above=True, maximum=0.5),
    ParameterSpec('trajectory.lead_time', Kind.DOUBLE, 'How far ahead of the clock the reference '
                  'is always published; also how far back a re-plan may replace samples', 's',
                  minimum=0.005, maximum=2.0),
    ParameterSpec('trajectory.stall_margin', Kind.DOUBLE, 'Extra horizon filled beyond the lead, '
                  'so that a timer stall this long still leaves the lead published', 's',
                  minimum=0.0, maximum=1.0),
    ParameterSpec('trajectory.replan_delay', Kind.DOUBLE, 'Delay from a command (setpoint, hold, '
                  'speed change) to the first re-planned sample', 's', minimum=0.0, maximum=1.0),
    ParameterSpec('trajectory.setpoint_interval', Kind.DOUBLE, 'Shortest time between two '
                  're-plans by setpoints: setpoints arriving faster wait, and only the latest '
                  'is planned (each re-plan re-sends the samples from now + replan_delay on)',
                  's', minimum=0.0, maximum=1.0),
    ParameterSpec('trajectory.exact_stop', Kind.BOOL, 'Stop at every corner of a path instead of '
                  'blending it within junction_tolerance'),
    ParameterSpec('trajectory.path_engine', Kind.BOOL, 'Run dense contours (from rest) with the '
                  'path engine: a smooth curve within the path tolerance, the feed from the '
                  'actuator limits along it (false: every path with the chord pieces)'),
    ParameterSpec('trajectory.feed_override', Kind.DOUBLE, 'Feed override: scales the speed '
                  'of feed moves and setpoints (above 1 only up to the machine limits)', minimum=0.0, maximum=2.0),
    ParameterSpec('trajectory.rapid_override', Kind.DOUBLE, 'Rapid override: scales the speed '
                  'of rapid moves (G0) of a part program', minimum=0.0, maximum=1.0),
    ParameterSpec('trajectory.junction_tolerance', Kind.DOUBLE, 'Largest distance of the '
                  'reference from a programmed path (merged vertices and corner blends)', 'm',
                  minimum=0.0, above=True, maximum=0.01),
    ParameterSpec('trajectory.max_path_segments', Kind.INTEGER, 'Most segments one Path message '
                  'may hold', minimum=1, maximum=1000000),
    ParameterSpec('trajectory.jerk_tolerance', Kind.DOUBLE, 'Allowed relative excess of an '
                  'actuator jerk over its limit on a sample (velocity and acceleration have none)',
                  minimum=0.0, maximum=1.0),
    ParameterSpec('trajectory.stamp_tolerance', Kind.DOUBLE, 'A setpoint or path whose non-zero '
                  'stamp is farther than this from the clock is refused', 's', minimum=0.0,
                  above=True),
    ParameterSpec('trajectory.resync_tolerance', Kind.DOUBLE, 'When idle, a measured tool '
                  'position (FK of joint_states) farther than this from the reference '
                  're-initialises the reference before the next move', 'm', minimum=0.0,
                  maximum=0.1),
    ParameterSpec('trajectory.start_lead', Kind.DOUBLE, 'A motion from rest (nothing of the '
                  'stream still buffered downstream) starts at least this long after its first '
                  'chunk is published (more when the measured round trips through the chain '
                  'call for it), instead of replan_delay after the command '
                  '(replan_delay is used when the node runs without real-time priority)', 's',
                  minimum=0.001, maximum=1.0),
    ParameterSpec('trajectory.jog_timeout', Kind.DOUBLE, 'Deadman of the jog input: no jog '
                  'message for this long -> jerk-limited stop', 's', minimum=0.01, maximum=1.0),
    ParameterSpec('trajectory.jog_lead', Kind.DOUBLE, 'How far ahead of the clock a jog stream '
                  'is published: a new jog command (and the deadman stop) acts after at most '
                  'this long; a stall of the node longer than this starves the driver', 's',
                  minimum=0.02, maximum=1.0),
    ParameterSpec('trajectory.jog_speed', Kind.DOUBLE, 'Largest jog speed per Cartesian axis '
                  '(a jog command is clipped to it)', 'm/s', minimum=0.0, maximum=1.0,
                  above=True),
)

KINEMATICS: tuple[ParameterSpec, ...] = (
    _realtime_priority('kinematics'),
    ParameterSpec('kinematics.marker_rate', Kind.DOUBLE, 'Rate of the machine_markers MarkerArray '
                  '(rails, sliders, legs, platform, workspace cube at the measured state)', 'Hz',
                  minimum=0.0, above=True, maximum=60.0),
    ParameterSpec('kinematics.tool_state_decimation', Kind.INTEGER, 'Publish tool_state and '
                  'tool_twist for every N-th joint_states message (1: all; FK of every message at '
                  '500 Hz costs a Python node about a fifth of a core)', minimum=1, maximum=100),
    ParameterSpec('kinematics.poll_period', Kind.DOUBLE, 'How often joint_states is drained, '
                  'all queued messages at once, and tool_state published for them (one executor '
                  'wake-up per message cost a tenth of a core at 500 Hz)', 's', minimum=0.0,
                  above=True, maximum=0.1),
)

GUARD: tuple[ParameterSpec, ...] = (
    _realtime_priority('guard'),
    ParameterSpec('guard.slow_psi_min', Kind.DOUBLE, 'Slow-down band: speed is scaled down where '
                  'psi_min falls below this', minimum=0.0, above=True, maximum=1.0),
    ParameterSpec('guard.slow_psi_max', Kind.DOUBLE, 'Slow-down band: speed is scaled down where '
                  'psi_max rises above this', minimum=1.0),
    ParameterSpec('guard.slow_kappa', Kind.DOUBLE, 'Slow-down band: speed is scaled down where the '
                  'condition number kappa rises above this', minimum=1.0),
    ParameterSpec('guard.halt_kappa', Kind.DOUBLE, 'Halt band: motion stops where kappa would rise '
                  'above this', minimum=1.0),
    ParameterSpec('guard.min_serial_margin', Kind.DOUBLE, 'Halt band: smallest |eta_i|/L allowed '
                  '(cosine between leg and actuator axis; 0 is the serial singularity)',
                  minimum=0.0, maximum=1.0),
    ParameterSpec('guard.min_parallel_margin', Kind.DOUBLE, 'Halt band: smallest |det A|/L^3 '
                  'allowed (0 is the parallel singularity)', minimum=0.0, maximum=1.0),
    ParameterSpec('guard.cube_tolerance', Kind.DOUBLE, 'How far a point may lie outside the '
                  'workspace cube before it is refused (numerical slack)', 'm', minimum=0.0,
                  maximum=0.01),
    ParameterSpec('guard.segment_check_step', Kind.DOUBLE, 'Spacing of the points at which a '
                  'straight segment is checked before it may run', 'm', minimum=0.0, above=True,
                  maximum=0.05),
    # --- the guard node's stream supervision (orthoglide_ros.safety.monitor) ---
    ParameterSpec('guard.position_tolerance', Kind.DOUBLE, 'Halt band: how far an actuator may '
                  'go beyond the workspace\'s actuator range [actuator_min, actuator_max]', 'm',
                  minimum=0.0, maximum=0.01),
    ParameterSpec('guard.rate_tolerance', Kind.DOUBLE, 'Halt band: relative slack on the actuator '
                  'velocity and acceleration limits (0.01 = 1 % above the limit is refused)',
                  minimum=0.0, maximum=0.5),
    ParameterSpec('guard.min_speed_scale', Kind.DOUBLE, 'Lowest speed_scale the slow-down band '
                  'publishes, so that a slowed motion creeps on into the halt band instead of '
                  'stalling', minimum=0.0, above=True, maximum=1.0),
    ParameterSpec('guard.watchdog_timeout', Kind.DOUBLE, 'Controlled stop when no reference '
                  'arrived for this long while the last forwarded sample is not at rest and that '
                  'sample is due within this time (the time the stop has to reach the driver); '
                  'keep it well below the trajectory node\'s lead', 's', minimum=0.001, maximum=1.0),
    ParameterSpec('guard.stale_tolerance', Kind.DOUBLE, 'A chunk whose first sample is due more '
                  'than this long ago is refused as stale', 's', minimum=0.0, maximum=1.0),
    ParameterSpec('guard.stop_sample_period', Kind.DOUBLE, 'Sample period of the jerk-limited '
                  'stop trajectory', 's', minimum=0.0001, maximum=0.01),
    ParameterSpec('guard.status_period', Kind.DOUBLE, 'Longest interval between two guard_status '
                  'messages while references flow (state changes are sent at once)', 's',
                  minimum=0.01, maximum=10.0),
)



def _per_axis(name: str, description: str, unit: str, above: bool = True) -> ParameterSpec:
    return ParameterSpec(name, Kind.DOUBLE_ARRAY, description + ' (actuators 1, 2, 3)', unit,
                         minimum=0.0, above=above, length=3, read_only=True)


def _driver(name: str, description: str, unit: str = '', minimum: float | None = 0.0,
            maximum: float | None = None, above: bool = True, read_only: bool = True
            ) -> ParameterSpec:
    return ParameterSpec(name, Kind.DOUBLE, description, unit, minimum=minimum, maximum=maximum,
                         above=above, read_only=read_only)


_AXIS_CHOICES = ('', 'actuator_x', 'actuator_y', 'actuator_z')

# The simulated servo axes (docs/driver.md). Physical and timing values are fixed for a run
# (read-only); the fault-injection values may be changed while it runs.
DRIVER: tuple[ParameterSpec, ...] = (
    _realtime_priority('driver'),
    _driver('driver.servo_period', 'Fixed step of the servo loop and of the simulation', 's',
            minimum=1e-4, maximum=0.01, above=False),
    _driver('driver.publish_rate', 'Rate of joint_states in simulated time (rounded to a whole '
            'number of servo steps)', 'Hz', minimum=1.0, maximum=10000.0, above=False),
    _per_axis('driver.slider_mass', 'Moving mass of each slider with its share of the legs', 'kg'),
    _driver('driver.platform_mass', 'Mass of the platform (tool, spindle, share of the legs), '
            'reflected onto the axes through J^T J', 'kg', above=False),
    _per_axis('driver.viscous_friction', 'Viscous friction coefficient', 'N s/m', above=False),
    _per_axis('driver.coulomb_friction', 'Coulomb (dry) friction force', 'N', above=False),
    _per_axis('driver.force_limit', 'Largest motor force', 'N'),
    _driver('driver.position_gain', 'Position-loop gain k_p (velocity command per m of error)',
            '1/s'),
    _driver('driver.velocity_gain', 'Velocity-loop gain k_v (acceleration per m/s of error)',
            '1/s'),
    _driver('driver.velocity_integral_gain', 'Velocity-loop integral gain k_i', '1/s^2',
            above=False),
    _driver('driver.velocity_feedforward', 'Fraction of the reference velocity fed forward',
            maximum=1.0, above=False),
    _driver('driver.acceleration_feedforward', 'Fraction of the reference acceleration fed '
            'forward (times the nominal mass)', maximum=1.0, above=False),
    _driver('driver.encoder_resolution', 'Encoder count: positions are quantised to it', 'm',
            maximum=1e-3),
    _driver('driver.measurement_noise', 'Standard deviation of the position noise before '
            'quantisation (0: none)', 'm', maximum=1e-3, above=False),
    _driver('driver.min_following_error', 'Following-error limit at rest (LinuxCNC MIN_FERROR)',
            'm', maximum=0.1),
    _driver('driver.max_following_error', 'Following-error limit at the largest actuator speed, '
            'scaled linearly with the reference speed in between (LinuxCNC FERROR)', 'm',
            maximum=0.1),
    _driver('driver.force_saturation_timeout', 'A motor force saturated for longer than this '
            'faults the drive', 's', maximum=10.0),
    _driver('driver.homing_speed', 'Speed at which the axes seek their home switches and '
            'return to rho = L', 'm/s', maximum=1.0),
    _driver('driver.quick_stop_deceleration', 'Deceleration of the quick-stop ramp (quick stop, '
            'fault reaction, stop at a soft limit); at least limits.max_actuator_acceleration',
            'm/s^2', maximum=1000.0),
    _driver('driver.soft_limit_margin', 'Soft limits: the workspace actuator range widened by '
            'this on both sides', 'm', maximum=0.05, above=False),
    _driver('driver.hard_limit_margin', 'Hard limit switches: this far beyond the soft limits',
            'm', maximum=0.05),
    ParameterSpec('driver.require_homing', Kind.BOOL, 'Refuse motion until the axes are homed '
                  '(false: the encoder reference is assumed right from the start)',
                  read_only=True),
    _driver('driver.watchdog_timeout', 'Stream lost: the last sample was not at rest and its '
            'time passed more than this ago (quick stop, then fault)', 's', maximum=10.0),
    ParameterSpec('driver.initial_position_offset', Kind.DOUBLE_ARRAY, 'Slider positions at '
                  'start-up relative to the isotropic point rho = L', 'm', minimum=-0.2,
                  maximum=0.2, length=3, read_only=True),
    ParameterSpec('driver.initial_encoder_error', Kind.DOUBLE_ARRAY, 'Error of the encoder '
                  'readings before homing (homing removes it)', 'm', minimum=-0.05, maximum=0.05,
                  length=3, read_only=True),
    ParameterSpec('driver.fault_injection.stuck_axis', Kind.STRING, 'Fault injection: this axis '
                  'is jammed (empty: none)', choices=_AXIS_CHOICES),
    ParameterSpec('driver.fault_injection.encoder_dropout_axis', Kind.STRING, 'Fault injection: '
                  "this axis' encoder reading freezes (empty: none)", choices=_AXIS_CHOICES),
    _driver('driver.fault_injection.feedback_delay', 'Fault injection: the controller sees '
            'encoder readings this old (rounded to servo steps)', 's', maximum=1.0, above=False,
            read_only=False),
    _driver('driver.fault_injection.force_scale', 'Fault injection: fraction of the force limit '
            'the motors deliver', maximum=1.0, read_only=False),
)

RECORDER: tuple[ParameterSpec, ...] = (
    ParameterSpec('recorder.topics', Kind.STRING_ARRAY, 'Topics to record (relative names resolve '
                  'in the node namespace); each is subscribed as soon as a publisher appears'),
    ParameterSpec('recorder.output', Kind.STRING, 'Bag file to write; empty: '
                  '<directory>/<prefix>_<YYYYmmdd_HHMMSS>.mcap'),
    ParameterSpec('recorder.directory', Kind.STRING, 'Directory of the bags when no output is given'),
    ParameterSpec('recorder.prefix', Kind.STRING, 'File name prefix of the bags when no output is given'),
    ParameterSpec('recorder.chunk_size', Kind.INTEGER, 'A chunk is compressed and written once it '
                  'holds this many bytes', 'bytes', minimum=1024, maximum=64 * 1024 * 1024),
    ParameterSpec('recorder.chunk_interval', Kind.DOUBLE, 'A chunk is written at the latest this '
                  'long after its first message (bounds what a killed recorder loses)', 's',
                  minimum=0.0, above=True, maximum=60.0),
    ParameterSpec('recorder.compression_level', Kind.INTEGER, 'zstd compression level of the chunks',
                  minimum=1, maximum=19),
    ParameterSpec('recorder.queue_size', Kind.INTEGER, 'Messages the writer queue holds before a '
                  'subscription callback waits for the writer thread', 'messages', minimum=100),
    ParameterSpec('recorder.subscription_depth', Kind.INTEGER, 'History depth of every recording '
                  'subscription (absorbs executor stalls at 1.5 kHz)', 'messages', minimum=1),
    ParameterSpec('recorder.niceness', Kind.INTEGER, 'Added to the recorder process\'s nice value '
                  'at start: on a saturated machine it yields the CPU to the motion nodes, its '
                  'subscription history and writer queue absorb the wait', minimum=0, maximum=19),
    ParameterSpec('recorder.discovery_period', Kind.DOUBLE, 'How often the graph is searched for '
                  'the configured topics', 's', minimum=0.0, above=True, maximum=10.0),
    ParameterSpec('recorder.poll_period', Kind.DOUBLE, 'How often every recording subscription '
                  'is drained, all its queued messages at once (one executor wake-up per message '
                  'cost a fifth of a core at 500 Hz joint_states); log times are the DDS receive '
                  'times, so it delays nothing in the bag. The subscription depth must hold a '
                  'period of the fastest topic', 's', minimum=0.0, above=True, maximum=1.0),
)

FOXGLOVE: tuple[ParameterSpec, ...] = (
    ParameterSpec('foxglove.host', Kind.STRING, 'Address the Foxglove WebSocket server binds '
                  '(127.0.0.1: this machine only)', read_only=True),
    ParameterSpec('foxglove.port', Kind.INTEGER, 'TCP port of the Foxglove WebSocket server '
                  '(0 picks a free one)', minimum=0, maximum=65535, read_only=True),
    ParameterSpec('foxglove.topics', Kind.STRING_ARRAY, 'Topics forwarded as ROS 2 channels '
                  '(ros2msg schema, the CDR bytes as received)', read_only=True),
    ParameterSpec('foxglove.scene_rate', Kind.DOUBLE, 'Rate of the 3D scene and transforms',
                  'Hz', minimum=0.0, above=True, maximum=100.0, read_only=True),
    ParameterSpec('foxglove.path_points', Kind.INTEGER, 'Tool-path points kept per path in the '
                  'scene (commanded and measured)', minimum=2, read_only=True),
    ParameterSpec('foxglove.discovery_period', Kind.DOUBLE, 'How often the graph is searched '
                  'for the configured topics', 's', minimum=0.0, above=True, maximum=10.0),
)

REPLAY: tuple[ParameterSpec, ...] = (
    ParameterSpec('replay.bag', Kind.STRING, 'The MCAP bag to replay (required)'),
    ParameterSpec('replay.rate', Kind.DOUBLE, 'Playback speed factor (2 plays twice as fast)',
                  minimum=0.0, above=True, maximum=100.0),
    ParameterSpec('replay.loop', Kind.BOOL, 'Start again from the beginning at the end of the bag'),
    ParameterSpec('replay.topics', Kind.STRING, 'Space-separated topics to replay; empty: all'),
    ParameterSpec('replay.remap', Kind.STRING, 'Space-separated FROM:=TO topic renames applied '
                  'to the recorded names; empty: none'),
    ParameterSpec('replay.start_offset', Kind.DOUBLE, 'Skip this much of the bag from its first '
                  'message', 's', minimum=0.0),
    ParameterSpec('replay.clock', Kind.BOOL, 'Publish /clock with the bag time, so that nodes with '
                  'use_sim_time follow the bag'),
    ParameterSpec('replay.clock_rate', Kind.DOUBLE, 'Rate of /clock messages', 'Hz', minimum=1.0,
                  maximum=1000.0),
    ParameterSpec('replay.start_paused', Kind.BOOL, 'Wait for ~/resume before the first message'),
    ParameterSpec('replay.restamp', Kind.BOOL, 'Move header stamps onto the live clock: each '
                  'non-zero stamp shifted by (publication time - recorded log time), so that '
                  'replayed commands are current for live nodes; false keeps the recorded '
                  'stamps (as ros2 bag play). Stamps are kept with replay.clock'),
    ParameterSpec('replay.delay', Kind.DOUBLE, 'Wait after creating the publishers before playing '
                  '(lets subscribers discover them)', 's', minimum=0.0, maximum=60.0),
)

# --- the offline checker (orthoglide check): tolerances, read from the bag's parameters --------
CHECK: tuple[ParameterSpec, ...] = (
    ParameterSpec('check.limit_tolerance', Kind.DOUBLE, 'Relative slack on the velocity, '
                  'acceleration and jerk limits (finite-difference jerk, rounding)', minimum=0.0,
                  maximum=0.1),
    ParameterSpec('check.max_following_error', Kind.DOUBLE, 'Largest |commanded - measured| '
                  'actuator position', 'm', minimum=0.0, above=True),
    ParameterSpec('check.max_contour_error', Kind.DOUBLE, 'Largest distance of the measured tool '
                  'point (FK of joint_states) from the Cartesian reference path', 'm', minimum=0.0,
                  above=True),
    ParameterSpec('check.max_straightness_error', Kind.DOUBLE, 'Largest distance of the Cartesian '
                  'reference from the line between the rests of a motion', 'm', minimum=0.0,
                  above=True),
    ParameterSpec('check.rest_speed', Kind.DOUBLE, 'Speed below which a reference sample counts '
                  'as at rest (splits motions into segments)', 'm/s', minimum=0.0, above=True),
    ParameterSpec('check.max_gap', Kind.DOUBLE, 'Largest gap between joint_states stamps', 's',
                  minimum=0.0, above=True),
    ParameterSpec('check.min_joint_state_rate', Kind.DOUBLE, 'Smallest mean joint_states rate',
                  'Hz', minimum=0.0),
    ParameterSpec('check.late_chunk_tolerance', Kind.DOUBLE, 'How long after its first sample '
                  'time a command chunk may be sent (its publish time)', 's', minimum=0.0),
    ParameterSpec('check.max_latency', Kind.DOUBLE, 'Largest time from a setpoint to the first '
                  'commanded motion', 's', minimum=0.0, above=True),
)

# --- part programs (orthoglide_ros.program): the interpreter's offsets, the check, the runner --
def _work_offset(code: int) -> ParameterSpec:
    return ParameterSpec(f'program.g{code}', Kind.DOUBLE_ARRAY, f'Origin of work coordinate system '
                         f'G{code}: where the program\'s X0 Y0 Z0 lies in the machine frame',
                         'm', minimum=-1.0, maximum=1.0, length=3)


PROGRAM: tuple[ParameterSpec, ...] = tuple(_work_offset(code) for code in range(54, 60)) + (
    ParameterSpec('program.g28_position', Kind.DOUBLE_ARRAY, 'Where G28 sends the tool, in the '
                  'machine frame', 'm', minimum=-1.0, maximum=1.0, length=3),
    ParameterSpec('program.path_tolerance', Kind.DOUBLE, 'Largest distance of the commanded path '
                  'from the programmed toolpath where a program gives no G64 P (blends of '
                  'consecutive moves)', 'm', minimum=0.0, above=True, maximum=0.01),
)

ALL: tuple[ParameterSpec, ...] = (MACHINE + TRAJECTORY + KINEMATICS + GUARD + DRIVER + RECORDER
                                  + FOXGLOVE + REPLAY + CHECK + PROGRAM)

SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in ALL}


def validate_values(values: Mapping[str, Any], specs: Iterable[ParameterSpec] = ALL,
                    source: str = 'parameters') -> dict[str, ParameterValue]:
    """Validate a flat {dotted name: value} map against ``specs``.

    Unknown keys and missing keys are errors (the message names the key and ``source``).
    """
    by_name = {spec.name: spec for spec in specs}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        raise ConfigError(f'{source}: unknown key {unknown[0]!r}')
    missing = sorted(set(by_name) - set(values))
    if missing:
        raise ConfigError(f'{source}: missing key {missing[0]!r}')
    try:
        return {name: by_name[name].validate(value) for name, value in values.items()}
    except ConfigError as error:
        raise ConfigError(f'{source}: {error}') from None


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested YAML maps to dotted names: {'machine': {'leg_length': 1}} -> {'machine.leg_length': 1}."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, f'{name}.'))
        else:
            flat[name] = value
    return flat
