"""supervisor node: thin shell around core/supervisor.Supervisor (AELA, docs/aela.md).

odom(k) + fdi_status(k) (+ the camera frame of step k-1) -> /aela/setpoint stamped k+1, and
/aela/mode (transient local) on every transition. /clock drives the watchdog when odom
stops; the watchdog watches what the consumers of the controller outputs accept (their
input reports on /diagnostics, the sim's /sim/status), never what was published: a dropped
message is not a failure, a consumer without usable input for the timeout is.
/aela/land orders a landing.
Parameter changes are validated at once and take effect at the next /sim/episode
(marker_period at once; STARTUP_ONLY ones are refused).
"""

from __future__ import annotations

import math
import struct
import sys
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from quadftc_ros import wire
from quadftc_ros.core.supervisor import Supervisor, SupervisorConfig
from quadftc_ros.core.supervisor_health import HealthMonitor, LatenessGuard
from quadftc_ros.core.trim import hold_setpoint
from quadftc_ros.core.types import EstimatedState, FaultEstimate, Setpoint
from quadftc_ros.core.world import load_world
from quadftc_ros.nodes import msgs as conv
from quadftc_ros.nodes.common import LATCHED_QOS, RELIABLE_QOS, run_node
from quadftc_ros.nodes.control_common import OdomDrivenNode
from quadftc_ros.nodes.step_node import (
    DIAGNOSTICS_TOPIC,
    REPORT_STEPS,
    StepInput,
    input_report_name,
)
from quadftc_ros.nodes.supervisor_markers import supervisor_markers
from quadftc_ros.nodes.supervisor_params import (
    STARTUP_ONLY,
    SUPERVISOR_PARAMETERS,
    core_values,
)
from quadftc_ros.nodes.writer_check import WriterCheck
from quadftc_ros.topology import SINGLE_WRITERS

#: The watchdog's reports (/diagnostics input reports, /sim/status) in realtime: periodic
#: state, 10 Hz, so best effort: a lost report is replaced by the next 0.1 s later. Reliable,
#: a supervisor that was not scheduled for a while waited for the writers to repair the
#: reports it missed before it got any newer one (ordered delivery), and saw every
#: controller output silent for as long as the repair took (graph test:
#: test_realtime_watchdog.py, 'no attitude_setpoint for 0.37 s' after a 0.35 s pause).
MONITOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
SMALL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2,
                       reliability=ReliabilityPolicy.RELIABLE)
#: Watched controller output -> (its consumer node, the consumer's label of that input in
#: its input report). The motor command's consumer is the sim (/sim/status).
WATCHED_CONSUMERS = {'attitude_setpoint': ('attitude_controller', 'attitude_setpoint'),
                     'rate_setpoint': ('rate_controller', 'rate_setpoint')}
#: rosgraph_msgs/Clock on the wire: int32 sec, uint32 nanosec after the 4-byte CDR header.
_CLOCK_STAMP = struct.Struct('<iI')
#: The base's parameters are part of the supervisor's own table (supervisor_params).
_OWN_PARAMETERS = tuple(p for p in SUPERVISOR_PARAMETERS
                        if p.name not in ('airframe_file', 'ts', 'lockstep', 'input_timeout'))


class SupervisorNode(OdomDrivenNode):
    """Parameters -> Supervisor core; messages -> core calls -> messages."""

    PARAMETERS = _OWN_PARAMETERS

    def __init__(self, **node_options: Any) -> None:
        self.core: Supervisor | None = None
        super().__init__('supervisor', **node_options)
        self.pub_sp = self.publisher(MultiDOFJointTrajectory, '/aela/setpoint')
        # Latched with depth 1, as a ROS 2 user expects of a state topic: a late joiner
        # (`ros2 topic echo --once /aela/mode`) gets the current mode, not the oldest kept
        # transition. Matched readers still get every transition (two in one step are two
        # writes, delivered as they are written); the full history is also on /rosout.
        self.pub_mode = self.create_publisher(String, '/aela/mode', LATCHED_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, '/aela/markers', SMALL_QOS)
        self.create_subscription(Image, '/sim/camera/image', self._on_image, SMALL_QOS)
        self.create_subscription(CameraInfo, '/sim/camera/camera_info', self._on_info,
                                 SMALL_QOS)
        # The watchdog's sim time while odom is missing: only the stamp is read.
        self.create_subscription(ClockMsg, '/clock', self._on_clock, RELIABLE_QOS, raw=True)
        namespace = self.get_namespace().rstrip('/')
        self._reports = {input_report_name(f'{namespace}/{node}'): (name, label)
                         for name, (node, label) in WATCHED_CONSUMERS.items()}
        monitor_qos = RELIABLE_QOS if self.lockstep else MONITOR_QOS
        self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics,
                                 monitor_qos, raw=True)
        # The simulator's deadline misses (10 Hz): shown in the mode's reason, not acted on.
        self.create_subscription(DiagnosticArray, '/sim/status', self._on_sim_status,
                                 monitor_qos)
        self.create_service(Trigger, '/aela/land', self._on_land)
        # The graph's safety monitor looks at every single-writer topic, not only its inputs.
        self.writers = WriterCheck(self, SINGLE_WRITERS)

    def secondary_inputs(self) -> tuple[StepInput, ...]:
        """fdi_status(k), when the supervisor responds to the FDI."""
        return (StepInput('fdi', DiagnosticArray, '/fdi/status',
                          wire.diagnostics_to_fault_estimate, optional=True,
                          what='fdi status'),)

    def input_enabled(self, name: str) -> bool:
        """/fdi/status is expected only with use_fdi (fixed at start-up)."""
        return bool(self.params['use_fdi'])

    # --- cores and parameters -------------------------------------------------------------
    def make_cores(self) -> None:
        """The core and the per-episode state (at start-up; later at each new episode)."""
        super().make_cores()
        if self.core is None:
            self.world = load_world(self.params['world']) if self.params['world'] else None
            self._build()

    def reset_cores(self) -> None:
        """New episode: a new core from the parameters as they are now."""
        self._build()

    def _build(self) -> None:
        config = SupervisorConfig.from_dict(core_values(self.params), self.nominal)
        self.core = Supervisor(config, self.nominal, self.world)
        self.monitor = HealthMonitor()  # what the watched inputs' consumers accepted
        self.health = self.monitor.report
        self.guard = LatenessGuard(REPORT_STEPS * self.period)  # realtime: see _behind
        self.camera = None
        self.frames: dict[int, np.ndarray] = {}  # camera frames by step
        self.published = 0
        self.logged_events = 0
        self.next_markers = -math.inf

    def live_change(self, changes: dict[str, Any]) -> str | None:
        """Validated now, applied at the next episode (marker_period at once)."""
        if set(STARTUP_ONLY) & set(changes):
            return f'{", ".join(STARTUP_ONLY)} are fixed at start-up'
        try:
            SupervisorConfig.from_dict(core_values({**self.params, **changes}),
                                       self.nominal)
        except ValueError as error:
            return str(error)
        self.params.update(changes)
        return None

    # --- inputs ---------------------------------------------------------------------------
    def on_accepted(self, name: str, step: int) -> None:
        """Odometry the supervisor could use: the watchdog's odom input."""
        if not name:
            self._seen('odom', self.time_of(step))

    def on_dropped(self, name: str, error: Exception) -> None:
        """A malformed odometry is dropped; only its absence for the timeout is a failure."""
        if not name:
            count = self.continuity.dropped.get('odom', 0)
            self.health.dropped['odom'] = f'{count} dropped, last: {error}'

    def _seen(self, name: str, t: float) -> None:
        """Watched input ``name`` was accepted with stamp t [s sim] by its consumer."""
        self.monitor.seen(name, t, time.monotonic())

    def _on_diagnostics(self, data: bytes) -> None:
        """The consumers' input reports: what they accepted of the controller outputs."""
        for status_name, (name, label) in self._reports.items():
            try:
                values = wire.diagnostics_to_key_values(data, status_name)
                accepted = float(values.get(f'{label}.accepted_t', 'nan'))
                dropped = int(values.get(f'{label}.dropped', '0'))
            except (wire.MessageError, ValueError):
                continue  # not a report of ours (or a malformed one): nothing learnt
            if not values or wire.stamp_ns(data) * 1e-9 < self.time_of(self._episode_start):
                continue  # absent from this message, or of the previous episode
            if math.isfinite(accepted):
                self._seen(name, accepted)
            if dropped:
                consumer = status_name.split(':')[0]
                why = values.get(f'{label}.last_drop', '')
                self.health.dropped[name] = f'{dropped} dropped by {consumer}, last: {why}'

    def _on_info(self, msg: CameraInfo) -> None:
        try:
            self.camera = conv.camera_model_from_msg(msg)
        except conv.MessageError as error:
            self.get_logger().warning(f'dropping camera_info: {error}')

    def _on_image(self, msg: Image) -> None:
        step = conv.step_from_msg(msg.header.stamp, self.period)
        if step < self._episode_start:
            return  # a frame of the previous episode
        try:
            self.frames[step] = conv.image_from_msg(msg)
        except conv.MessageError as error:
            self.get_logger().warning(f'dropping image: {error}')

    def _on_clock(self, data: bytes) -> None:
        """Watchdog without odom: only publishes while odom is late by more than a step."""
        if len(data) < _CLOCK_STAMP.size + 4:
            return
        sec, nanosec = _CLOCK_STAMP.unpack_from(data, 4)  # after the CDR header
        self._watchdog(sec + nanosec * 1e-9)

    def _behind(self, t: float) -> bool:
        """Realtime: True while the supervisor processes sim time t [s] late (its own queue).

        It would take its own lateness for everybody's silence (core/supervisor_health.py
        ``LatenessGuard``). Never in lockstep (sim time is not wall time there).
        """
        if self.lockstep:
            return False
        behind = self.guard.behind(t, time.monotonic())
        if self.guard.lateness is not None:
            self.get_logger().warning(
                f't={t:.2f}: supervisor {1e3 * self.guard.lateness:.0f} ms behind its inputs: '
                'the watchdog waits until it has caught up', throttle_duration_sec=1.0)
        return behind

    def _watchdog(self, t: float) -> None:
        if t - self.health.last_seen.get('odom', -math.inf) <= 1.5 * self.period:
            return
        if self._behind(t):
            return  # behind its own queue: what looks silent may be waiting in it
        self._silence()
        sp = self.core.tick(t, self.health)
        if sp is not None:
            self.pub_sp.publish(wire.setpoint_to_trajectory(sp))
        self._publish_modes()

    def _on_sim_status(self, msg: DiagnosticArray) -> None:
        values = conv.key_values_from_msg(msg, 'sim')
        try:
            accepted = float(values.get('command_accepted_t', 'nan'))
        except ValueError:
            accepted = math.nan
        if math.isfinite(accepted) and accepted >= self.time_of(self._episode_start):
            self._seen('motor_command', accepted)
        if 'timing_problem' not in values or self.core.last_time is None:
            return
        self.core.report_timing(self.core.last_time, values['timing_problem'])
        self._publish_modes()

    def _check_writers(self) -> None:
        """A foreign publisher anywhere in the chain: FAILSAFE, or noted (on_foreign_publisher)."""
        super()._check_writers()
        text = self.writers.text()
        if text != self.core.foreign_problem:
            self.core.report_foreign(self.core.last_time or 0.0, text)
            self._publish_modes()

    def _on_land(self, request: Trigger.Request, response: Trigger.Response):
        response.success, response.message = self.core.request_landing()
        return response

    def _silence(self) -> None:
        """Wall time each watched input has been silent while the supervisor listened."""
        self.monitor.silence(time.monotonic(), self.guard.listening_since)

    # --- the step ---------------------------------------------------------------------------
    def trim(self, step: int, est: EstimatedState) -> None:
        """The chain's start: hold where the vehicle is, for k0 (core/trim.py)."""
        self.outputs.publish(self.pub_sp, wire.setpoint_to_trajectory(
            hold_setpoint(self.time_of(step), est)))

    def compute(self, step: int, est: EstimatedState, secondary: dict[str, Any],
                first: bool) -> None:
        """odom(k) + fdi_status(k) (+ camera) -> setpoint(k+1), modes, markers."""
        # _behind first: it is what notices that the supervisor itself was not running (and
        # moves _listening_since past the pause); silences measured before it would count
        # the supervisor's own pause as every input's (a FAILSAFE 'no attitude_setpoint for
        # 0.45 s' after a 0.35 s SIGSTOP, when odom rather than /clock woke it first).
        behind = self._behind(est.t)
        self._silence()
        health = None if behind else self.health  # see _behind
        fault = secondary.get('fdi')
        # Step k uses the frame of step k - 1: the sim sent it before it could step to k, so
        # it is always in before odom(k), whatever the load (the newest frame at hand would
        # be k's or k - 1's depending on arrival order: a run that would not repeat).
        pixels = self.frames.pop(step - 1, None)
        for old in [s for s in self.frames if s < step]:
            del self.frames[old]
        image = camera = None
        if pixels is not None and self.camera is not None:
            image, camera = pixels, self.camera
        try:
            sp = self.core.update(est, fault or FaultEstimate(est.t), image=image,
                                  camera=camera, health=health)
        except ValueError as error:  # never leave the position loop without a setpoint
            self.get_logger().error(f't={est.t:.2f}: {error}; holding')
            sp = Setpoint(t=est.t + self.period, position=np.nan_to_num(est.position))
        self.outputs.publish(self.pub_sp, wire.setpoint_to_trajectory(sp))
        self._publish_modes()
        if est.t >= self.next_markers:
            self.next_markers = est.t + float(self.params['marker_period'])
            self.pub_markers.publish(supervisor_markers(self.core, est.t))

    def _publish_modes(self) -> None:
        for t, mode, reason in self.core.transitions[self.published:]:
            self.pub_mode.publish(conv.mode_to_msg(f'{mode}: {reason}'))
            self.get_logger().info(f'[t={t:.2f}] {mode}: {reason}')
        self.published = len(self.core.transitions)
        # Decisions that are not mode changes (site moves, the plan waiting): log only.
        for t, text in self.core.events[self.logged_events:]:
            self.get_logger().info(f'[t={t:.2f}] {text}')
        self.logged_events = len(self.core.events)


def main(args=None) -> int:
    """Entry point of ``ros2 run quadftc_ros supervisor``."""
    return run_node(SupervisorNode, args)


if __name__ == '__main__':
    sys.exit(main())
