"""supervisor node: thin shell around core/supervisor.Supervisor (AELA, docs/aela.md).

odom(k) + fdi_status(k) (+ the latest camera frame) -> /aela/setpoint stamped k+1, and
/aela/mode (transient local) on every transition. /clock drives the watchdog when odom
stops; the controller outputs are watched for silence and NaN. /aela/land orders a landing.
Parameter changes are validated at once and take effect at the next /sim/episode
(marker_period at once; STARTUP_ONLY ones are refused).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String, UInt32
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.step_sync import StepSync
from quadftc_ros.core.supervisor import HealthReport, Supervisor, SupervisorConfig
from quadftc_ros.core.types import FaultEstimate, Setpoint
from quadftc_ros.core.world import load_world
from quadftc_ros.nodes import conversions as conv
from quadftc_ros.nodes.common import (
    LATCHED_QOS,
    RELIABLE_QOS,
    StepOutputs,
    declare_parameters,
    run_node,
    step_input_qos,
)
from quadftc_ros.nodes.supervisor_params import STARTUP_ONLY, SUPERVISOR_PARAMETERS

SMALL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2,
                       reliability=ReliabilityPolicy.RELIABLE)
WATCHED_TOPICS = {'rate_setpoint': '/control/rate_setpoint',
                  'attitude_setpoint': '/control/attitude_setpoint',
                  'motor_command': '/control/motor_command'}


class SupervisorNode(Node):
    """Parameters -> Supervisor core; messages -> core calls -> messages."""

    def __init__(self) -> None:
        super().__init__('supervisor')
        self.params: dict[str, Any] = declare_parameters(self, SUPERVISOR_PARAMETERS,
                                                         self._on_change)
        self.nominal = load_airframe(self.params['airframe_file'] or None, 'nominal')
        self.world = load_world(self.params['world']) if self.params['world'] else None
        self.ts = float(self.params['ts'])
        self._episode: int | None = None
        self._build()
        self.pub_sp = self.create_publisher(MultiDOFJointTrajectory, '/aela/setpoint',
                                            RELIABLE_QOS)
        # Latched with depth 1, as a ROS 2 user expects of a state topic: a late joiner
        # (`ros2 topic echo --once /aela/mode`) gets the current mode, not the oldest kept
        # transition. Matched readers still get every transition (two in one step are two
        # writes, delivered as they are written); the full history is also on /rosout.
        self.pub_mode = self.create_publisher(String, '/aela/mode', LATCHED_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, '/aela/markers', SMALL_QOS)
        qos = step_input_qos(bool(self.params['lockstep']))  # fixed at start-up
        self.create_subscription(Odometry, '/ekf/odom', self._on_odom, qos)
        self.create_subscription(DiagnosticArray, '/fdi/status', self._on_fdi, qos)
        self.create_subscription(Image, '/sim/camera/image', self._on_image, SMALL_QOS)
        self.create_subscription(CameraInfo, '/sim/camera/camera_info', self._on_info,
                                 SMALL_QOS)
        self.create_subscription(UInt32, '/sim/episode', self._on_episode, LATCHED_QOS)
        self.create_subscription(ClockMsg, '/clock', self._on_clock, RELIABLE_QOS)
        for name, topic in WATCHED_TOPICS.items():
            self.create_subscription(JointState, topic,
                                     lambda msg, n=name: self._on_watched(n, msg), qos)
        self.create_service(Trigger, '/aela/land', self._on_land)
        self.create_timer(0.02, self._poll, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _build(self) -> None:
        """(Re)create the core and the per-episode state from the current parameters."""
        config = SupervisorConfig.from_dict(dict(self.params), self.nominal)
        self.core = Supervisor(config, self.nominal, self.world)
        self.sync = StepSync({'fdi': 0}, lockstep=bool(self.params['lockstep']),
                             timeout_s=float(self.params['input_timeout']),
                             optional_before=('fdi',),
                             source_present=lambda _: bool(self.params['use_fdi']))
        self.health = HealthReport()
        self.arrived: dict[str, float] = {}  # wall time of each input's latest message
        self.camera = None
        self.frame: tuple[float, np.ndarray] | None = None
        self.published = 0
        self.logged_events = 0
        self.started = False
        self.outputs = StepOutputs()  # republish cascade (nodes/common.StepOutputs)
        self.next_markers = -math.inf

    def _on_change(self, changes: dict[str, Any]) -> str | None:
        if set(STARTUP_ONLY) & set(changes):
            return f'{", ".join(STARTUP_ONLY)} are fixed at start-up'
        try:
            SupervisorConfig.from_dict({**self.params, **changes}, self.nominal)
        except ValueError as error:
            return str(error)
        self.params.update(changes)  # applied at the next episode
        return None

    def _on_episode(self, msg: UInt32) -> None:
        if self._episode is not None and msg.data != self._episode:
            self._build()
        self._episode = msg.data

    def _on_odom(self, msg: Odometry) -> None:
        try:
            est = conv.odometry_to_estimated_state(msg)
        except conv.MessageError:
            self.health.non_finite.add('odom')
            self._on_clock(None)
            return
        self.health.last_seen['odom'] = est.t
        self.arrived['odom'] = time.monotonic()
        step = conv.step_from_stamp(msg.header.stamp, self.ts)
        if self.outputs.pass_on_duplicate(step, bool(self.params['lockstep'])):
            return  # the sim is republishing a step: passed on
        self.sync.push_primary(step, est, time.monotonic())
        self._poll()

    def _on_fdi(self, msg: DiagnosticArray) -> None:
        if not self.params['use_fdi']:
            return
        try:
            fault = conv.diagnostics_to_fault_estimate(msg)
        except conv.MessageError as error:
            self.get_logger().warning(f'dropping fdi status: {error}')
            return
        self.sync.push_secondary('fdi', conv.step_from_stamp(msg.header.stamp, self.ts), fault)
        self._poll()

    def _on_info(self, msg: CameraInfo) -> None:
        try:
            self.camera = conv.camera_model_from_info(msg)
        except conv.MessageError as error:
            self.get_logger().warning(f'dropping camera_info: {error}')

    def _on_image(self, msg: Image) -> None:
        try:
            self.frame = (conv.time_from_stamp(msg.header.stamp), conv.array_from_image(msg))
        except conv.MessageError as error:
            self.get_logger().warning(f'dropping image: {error}')

    def _on_watched(self, name: str, msg: JointState) -> None:
        self.health.last_seen[name] = conv.time_from_stamp(msg.header.stamp)
        self.arrived[name] = time.monotonic()
        if not all(math.isfinite(v) for v in [*msg.position, *msg.velocity]):
            self.health.non_finite.add(name)

    def _on_clock(self, msg: ClockMsg | None) -> None:
        """Watchdog without odom: only publishes while odom is late by more than a step."""
        t = conv.time_from_stamp(msg.clock) if msg is not None else self.core.last_time or 0.0
        if t - self.health.last_seen.get('odom', -math.inf) <= 1.5 * self.ts and (
                'odom' not in self.health.non_finite):
            return
        self._silence()
        sp = self.core.tick(t, self.health)
        if sp is not None:
            self.pub_sp.publish(conv.setpoint_to_trajectory(sp))
        self._publish_modes()

    def _on_land(self, request: Trigger.Request, response: Trigger.Response):
        response.success, response.message = self.core.request_landing()
        return response

    def _silence(self) -> None:
        now = time.monotonic()
        self.health.silent_for = {n: now - t for n, t in self.arrived.items()}

    def _poll(self) -> None:
        self._silence()
        for ready in self.sync.poll(time.monotonic()):
            self.outputs.begin(ready.step)
            self._compute(ready.primary, ready.secondary.get('fdi'))

    def _compute(self, est, fault: FaultEstimate | None) -> None:
        image = camera = None
        if self.frame is not None and self.camera is not None and self.frame[0] <= est.t + 1e-9:
            image, camera = self.frame[1], self.camera
            self.frame = None
        if not self.started:
            self.started = True  # trim for step k0: hold where the vehicle is
            hold = Setpoint(t=est.t, position=np.nan_to_num(est.position))
            self.outputs.publish(self.pub_sp, conv.setpoint_to_trajectory(hold))
        try:
            sp = self.core.update(est, fault or FaultEstimate(est.t), image=image,
                                  camera=camera, health=self.health)
        except ValueError as error:  # never leave the position loop without a setpoint
            self.get_logger().error(f't={est.t:.2f}: {error}; holding')
            sp = Setpoint(t=est.t + self.ts, position=np.nan_to_num(est.position))
        self.outputs.publish(self.pub_sp, conv.setpoint_to_trajectory(sp))
        self._publish_modes()
        if est.t >= self.next_markers:
            self.next_markers = est.t + float(self.params['marker_period'])
            core = self.core
            path = core.trajectory.positions(0.2) if core.trajectory is not None else None
            self.pub_markers.publish(conv.aela_markers(
                est.t, site=core.chosen_site, path=path, mode=core.mode_text,
                site_radius=core.config.landing_site.required_clearance,
                candidates=[tr.position for tr in core.tracker.tracks]))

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
