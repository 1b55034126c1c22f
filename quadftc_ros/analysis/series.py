"""A recorded run as numpy time series, decoded from the bag's own embedded schemas.

Messages are decoded with mcap_ros2 from the ``ros2msg`` definitions stored in the bag, so
analysis needs no ROS installation. Times are message stamps [s, sim time] (header.stamp),
not log times: in lockstep they are the exact step times.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from quadftc_ros.bag.reader import BagReader
from quadftc_ros.core.frames import euler_from_quat

__all__ = ['Run', 'load_run', 'Series']

#: Topics the analysis reads (the rest of the bag is ignored).
TOPICS = ('/sim/ground_truth', '/aela/setpoint', '/fdi/status', '/sim/status',
          '/control/motor_command', '/control/wrench', '/sim/motor_speeds', '/aela/mode',
          '/parameter_events', '/ekf/odom', '/clock')
MOTORS = ('motor_1', 'motor_2', 'motor_3', 'motor_4')


@dataclass
class Series:
    """Samples of one signal: t [s] (n,), values (n, m)."""

    t: np.ndarray
    values: np.ndarray

    @classmethod
    def empty(cls, width: int) -> Series:
        """No samples."""
        return cls(np.zeros(0), np.zeros((0, width)))

    def __len__(self) -> int:
        """Number of samples."""
        return len(self.t)

    def window(self, start: float, end: float) -> Series:
        """Samples with start <= t < end."""
        mask = (self.t >= start) & (self.t < end)
        return Series(self.t[mask], self.values[mask])


@dataclass
class Run:
    """One run's signals.

    Attributes:
        position, euler, body_rates: truth [m, map], (phi, theta, psi) [rad], [p, q, r]
            [rad/s, FLU], from /sim/ground_truth.
        setpoint: (x, y, z, yaw) [m, rad] from /aela/setpoint (stamped for the step it is
            meant for).
        ekf_rates: [p, q, r] [rad/s] from /ekf/odom (twist.angular), if recorded.
        wrench: (u_z [N], u_phi, u_theta, u_psi [N m]) from /control/wrench.
        motor_speeds, motor_commands: [rad/s] per motor.
        estimated_loss: per motor, from /fdi/status; detected_at: per motor [s] or NaN
            (the latest reported).
        applied_loss: per motor, from /sim/status (the truth the sim applied).
        timeouts: lockstep timeouts counted by the sim (latest /sim/status).
        touchdown: {t, speed, tilt} from /sim/status, or None.
        modes: (t [s], text) of every /aela/mode message (its log time in sim time).
        fault_parameters: (t [s], node, name, value) of motor_loss / fault_* parameter
            events (the injections), from /parameter_events; t is the bag's log time in sim
            time, not the event's stamp: the sim is the clock source and stamps its own
            events with the system clock.

    """

    path: Path
    position: Series = field(default_factory=lambda: Series.empty(3))
    euler: Series = field(default_factory=lambda: Series.empty(3))
    body_rates: Series = field(default_factory=lambda: Series.empty(3))
    setpoint: Series = field(default_factory=lambda: Series.empty(4))
    ekf_rates: Series = field(default_factory=lambda: Series.empty(3))
    wrench: Series = field(default_factory=lambda: Series.empty(4))
    motor_speeds: Series = field(default_factory=lambda: Series.empty(4))
    motor_commands: Series = field(default_factory=lambda: Series.empty(4))
    estimated_loss: Series = field(default_factory=lambda: Series.empty(4))
    detected_at: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    applied_loss: Series = field(default_factory=lambda: Series.empty(4))
    timeouts: int = 0
    sim_step: int = 0
    touchdown: dict[str, float] | None = None
    modes: list[tuple[float, str]] = field(default_factory=list)
    fault_parameters: list[tuple[float, str, str, object]] = field(default_factory=list)
    complete: bool = True
    loss: str = ''  # what a partly readable bag lost (BagReader.loss); '' when whole

    @property
    def label(self) -> str:
        """A short name for tables and legends."""
        name = self.path.name
        return name[:-5] if name.endswith('.mcap') else name


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _float(text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def _named(names, values, wanted=MOTORS) -> list[float]:
    table = dict(zip(names, values, strict=False))
    return [float(table.get(n, math.nan)) for n in wanted]


def _parameter_value(value) -> object:
    # rcl_interfaces/ParameterType codes -> the ParameterValue field that holds the value.
    fields = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
              6: 'bool_array_value', 7: 'integer_array_value', 8: 'double_array_value',
              9: 'string_array_value'}
    name = fields.get(int(value.type))
    data = getattr(value, name) if name else None
    return list(data) if isinstance(data, (list, tuple)) or hasattr(data, 'tolist') else data


class _Collector:
    def __init__(self) -> None:
        self.rows: dict[str, list] = {}

    def add(self, key: str, t: float, values) -> None:
        self.rows.setdefault(key, []).append((t, list(values)))

    def series(self, key: str, width: int) -> Series:
        rows = self.rows.get(key)
        if not rows:
            return Series.empty(width)
        rows.sort(key=lambda r: r[0])
        t = np.array([r[0] for r in rows])
        values = np.array([r[1] for r in rows], dtype=float).reshape(len(rows), width)
        # Lockstep republishes a step while it waits: keep one sample per stamp.
        keep = np.concatenate([[True], np.diff(t) > 0])
        return Series(t[keep], values[keep])


def load_run(path: str | os.PathLike) -> Run:
    """Decode the analysed topics of one bag (truncated bags: up to the last chunk).

    Raises:
        quadftc_ros.bag.BagReadError: when the path is not a readable bag.

    """
    reader = BagReader(path)
    run = Run(Path(path))
    rows = _Collector()
    decoders: dict[str, object] = {}
    factory = DecoderFactory()
    for message in reader.messages(TOPICS):
        decode = decoders.get(message.topic)
        if decode is None:
            info = reader.topics[message.topic]
            # mcap_ros2 caches decoders by schema id: one id per topic.
            decode = factory.decoder_for('cdr', Schema(
                id=len(decoders) + 1, name=info.type_name, encoding='ros2msg',
                data=info.definition.encode()))
            decoders[message.topic] = decode
        msg = decode(message.data)
        _absorb(run, rows, message.topic, msg, message.log_time_ns * 1e-9)
    run.position = rows.series('position', 3)
    run.euler = rows.series('euler', 3)
    run.body_rates = rows.series('rates', 3)
    run.setpoint = rows.series('setpoint', 4)
    run.ekf_rates = rows.series('ekf_rates', 3)
    run.wrench = rows.series('wrench', 4)
    run.motor_speeds = rows.series('speeds', 4)
    run.motor_commands = rows.series('commands', 4)
    run.estimated_loss = rows.series('est_loss', 4)
    run.applied_loss = rows.series('applied', 4)
    # Unstamped messages are timed by their log time, which is the recorder's clock: sim
    # time in a graph run, but the system clock for a recorder started without
    # use_sim_time (as rosbag2 records). /clock maps either onto sim time.
    to_sim = _log_to_sim_time(rows.series('clock', 1))
    run.modes = sorted(((to_sim(t), text) for t, text in run.modes), key=lambda m: m[0])
    run.fault_parameters = [(to_sim(t), *rest) for t, *rest in run.fault_parameters]
    run.complete = reader.complete
    run.loss = reader.loss
    return run


def _log_to_sim_time(clock: Series):
    """Log time [s] -> sim time [s] from the (log time, /clock) pairs; identity without."""
    if len(clock) < 2:
        return lambda t: t
    log_t, sim_t = clock.t, clock.values[:, 0]
    return lambda t: float(np.interp(t, log_t, sim_t))


def _absorb(run: Run, rows: _Collector, topic: str, msg, log_time: float) -> None:
    if topic == '/clock':
        rows.add('clock', log_time, (msg.clock.sec + msg.clock.nanosec * 1e-9,))
    elif topic == '/sim/ground_truth':
        t = _stamp(msg.header)
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        rows.add('position', t, (p.x, p.y, p.z))
        rows.add('euler', t, euler_from_quat(np.array([q.w, q.x, q.y, q.z])))
        w = msg.twist.twist.angular
        rows.add('rates', t, (w.x, w.y, w.z))
    elif topic == '/ekf/odom':
        w = msg.twist.twist.angular
        rows.add('ekf_rates', _stamp(msg.header), (w.x, w.y, w.z))
    elif topic == '/aela/setpoint':
        if not msg.points or not msg.points[0].transforms:
            return
        tf = msg.points[0].transforms[0]
        yaw = euler_from_quat(np.array([tf.rotation.w, tf.rotation.x, tf.rotation.y,
                                        tf.rotation.z]))[2]
        tr = tf.translation
        rows.add('setpoint', _stamp(msg.header), (tr.x, tr.y, tr.z, yaw))
    elif topic == '/control/wrench':
        f, m = msg.wrench.force, msg.wrench.torque
        rows.add('wrench', _stamp(msg.header), (f.z, m.x, m.y, m.z))
    elif topic in ('/sim/motor_speeds', '/control/motor_command'):
        key = 'speeds' if topic == '/sim/motor_speeds' else 'commands'
        rows.add(key, _stamp(msg.header), _named(msg.name, msg.velocity))
    elif topic == '/fdi/status':
        losses, detected = [math.nan] * 4, [math.nan] * 4
        for status in msg.status:
            if status.name in MOTORS:
                values = {kv.key: kv.value for kv in status.values}
                i = MOTORS.index(status.name)
                losses[i] = _float(values.get('estimated_loss', 'nan'))
                if math.isnan(losses[i]):
                    losses[i] = 1.0 - _float(values.get('effectiveness', 'nan'))
                detected[i] = _float(values.get('detected_at', 'nan'))
        rows.add('est_loss', _stamp(msg.header), losses)
        run.detected_at = np.array(detected)
    elif topic == '/sim/status':
        for status in msg.status:
            if status.name != 'sim':
                continue
            values = {kv.key: kv.value for kv in status.values}
            t = _float(values.get('t', 'nan'))
            t = _stamp(msg.header) if math.isnan(t) else t
            loss = [_float(v) for v in values.get('motor_loss', '').split(',') if v]
            if len(loss) == 4:
                rows.add('applied', t, loss)
            run.timeouts = max(run.timeouts, int(_float(values.get('timeouts', '0')) or 0))
            run.sim_step = max(run.sim_step, int(_float(values.get('step', '0')) or 0))
            if values.get('touchdown') == 'True' and run.touchdown is None:
                run.touchdown = {'t': _float(values.get('touchdown_t')),
                                 'speed': _float(values.get('touchdown_speed')),
                                 'tilt': _float(values.get('touchdown_tilt'))}
    elif topic == '/aela/mode':
        run.modes.append((log_time, str(msg.data)))
    elif topic == '/parameter_events':
        for group in (msg.new_parameters, msg.changed_parameters):
            for param in group:
                if param.name == 'motor_loss' or param.name.startswith('fault_'):
                    run.fault_parameters.append((log_time, msg.node, param.name,
                                                 _parameter_value(param.value)))
