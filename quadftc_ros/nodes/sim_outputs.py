"""What the `sim` node publishes: per-step outputs, camera frames and /sim/status.

Kept apart from the node (nodes/sim.py), which decides *when* to step: this module owns the
publishers, the pre-allocated per-step messages and the memory of what went out for the
current step, so that a lockstep wait can republish exactly the same messages.

Size: a node helper, not a node: the publishers, the per-step messages with their republish
memory, and the camera frame.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image, Imu, JointState
from std_msgs.msg import UInt32

from quadftc_ros import wire
from quadftc_ros.core.camera import DownwardCamera
from quadftc_ros.core.sim_session import SimSession
from quadftc_ros.nodes import msgs as conv
from quadftc_ros.nodes.common import LATCHED_QOS, OUTPUT_QOS, RELIABLE_QOS
from quadftc_ros.nodes.msgs.wind import wind_to_msg

__all__ = ['SimOutputs', 'CAMERA_QOS']

#: Images: reliable (lockstep runs must be reproducible) but only the 2 newest queued.
CAMERA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)


class SimOutputs:
    """The sim node's publishers and the outputs of the step currently published.

    Attributes:
        step_published: whether any step went out yet (a paused start publishes nothing).
        last_publish: monotonic wall time [s] of the latest (re)publish.

    """

    def __init__(self, node: Node) -> None:
        """Create every publisher of the sim's contract (docs/simulator.md) on ``node``."""
        pub = node.create_publisher
        self._imu = pub(Imu, '/sim/imu', OUTPUT_QOS)
        self._position = pub(PointStamped, '/sim/position', OUTPUT_QOS)
        self._velocity = pub(Vector3Stamped, '/sim/velocity', OUTPUT_QOS)
        self._speeds = pub(JointState, '/sim/motor_speeds', OUTPUT_QOS)
        self._clock = pub(ClockMsg, '/clock', OUTPUT_QOS)
        self._truth = pub(Odometry, '/sim/ground_truth', OUTPUT_QOS)
        self._status = pub(DiagnosticArray, '/sim/status', RELIABLE_QOS)
        self._episode = pub(UInt32, '/sim/episode', LATCHED_QOS)
        self._image = pub(Image, '/sim/camera/image', CAMERA_QOS)
        self._info = pub(CameraInfo, '/sim/camera/camera_info', CAMERA_QOS)
        self._wind = pub(Vector3Stamped, '/sim/wind', OUTPUT_QOS)
        self._messages: wire.SimOutputEncoder | None = None
        self._sent: list[tuple[Any, Any]] = []
        self._status_msg: DiagnosticArray | None = None
        self.step_published = False
        self.last_publish = 0.0
        self.restart()

    def restart(self) -> None:
        """After a reset: the next step gets a status and a camera frame whatever is due."""
        self._last_status_step: int | None = None
        self._last_touchdown = None
        self._last_loss: tuple[float, ...] | None = None
        self._camera_step = -1

    def make_messages(self, session: SimSession) -> None:
        """Allocate the per-step encoder (IMU covariances = the configured variances).

        The six per-step messages go out as CDR bytes (quadftc_ros.wire), byte-identical to
        the typed messages of conv.SimOutputMessages, without rclpy's message conversion.
        """
        noise = session.simulator.config.noise
        scale = 1.0 if noise.enabled else 0.0
        self._messages = wire.SimOutputEncoder(scale * noise.gyro_std**2,
                                               scale * noise.accel_std**2,
                                               scale * noise.attitude_std**2)

    def publish_episode(self, episode: int) -> None:
        """The latched episode counter."""
        self._episode.publish(UInt32(data=episode))

    def publish_step(self, session: SimSession, camera: DownwardCamera | None, seed: int,
                     status_period: float, episode: int) -> None:
        """Step k's sensors, clock and truth, then status (when due) and the camera frame."""
        sim = session.simulator
        t, state, sample = sim.t, sim.state, sim.sensors()
        msgs = self._messages
        msgs.fill(t, sample, state.position, state.velocity, state.quaternion,
                  state.angular_velocity, state.rotor_speeds)
        sent = [(self._imu, msgs.imu), (self._position, msgs.position),
                (self._velocity, msgs.velocity), (self._speeds, msgs.motor_speeds),
                (self._clock, msgs.clock), (self._truth, msgs.ground_truth)]
        # Sensors first: the next step's critical path (sim -> ekf -> ...) starts with them.
        for publisher, msg in sent:
            publisher.publish(msg)
        if sim.wind_active:
            # The wind over this step, ground truth; in still air nothing (no cost, the
            # still-air graph's traffic unchanged).
            sent.append((self._wind, wind_to_msg(t, sim.wind)))
            self._wind.publish(sent[-1][1])
        self._sent = sent
        self.step_published = True
        period_steps = max(1, round(status_period / sim.output_period))
        if self._last_status_step is None or sim.step_index - self._last_status_step >= \
                period_steps or sim.touchdown is not self._last_touchdown or \
                tuple(sim.motor_loss) != self._last_loss:
            # Events (touchdown, a scheduled fault taking effect) go out at once.
            self.publish_status(session, episode)
        self._camera_if_due(session, camera, seed)
        self.last_publish = time.monotonic()

    def republish(self, session: SimSession, camera: DownwardCamera | None, seed: int) -> None:
        """Step k's outputs again (same stamps) while the lockstep wait goes on."""
        self._camera_if_due(session, camera, seed)
        for publisher, msg in self._sent:
            publisher.publish(msg)
        if self._status_msg is not None:
            self._status.publish(self._status_msg)
        self.last_publish = time.monotonic()

    def publish_status(self, session: SimSession, episode: int) -> None:
        """/sim/status now (WARN once a timeout or overrun happened)."""
        sim = session.simulator
        level = DiagnosticStatus.WARN if session.degraded else DiagnosticStatus.OK
        message = session.timing_problem() or session.last_error or 'running'
        self._status_msg = conv.key_values_to_msg(
            sim.t, 'sim', ord(level), message,
            {**session.status_values(), 'episode': episode})
        self._status.publish(self._status_msg)
        self._last_status_step = sim.step_index
        self._last_touchdown = sim.touchdown
        self._last_loss = tuple(sim.motor_loss)

    def _camera_if_due(self, session: SimSession, camera: DownwardCamera | None,
                       seed: int) -> None:
        """The downward image of the true pose and its intrinsics, on camera steps.

        Rendered only for subscribers (1-3 ms a frame), once per step; the per-frame seed
        makes every image the same whoever subscribed when.
        """
        sim = session.simulator
        if camera is None or self._camera_step == sim.step_index:
            return
        steps = max(1, round(camera.config.period / sim.output_period))
        if round(sim.episode_time / sim.output_period) % steps or \
                self._image.get_subscription_count() + \
                self._info.get_subscription_count() == 0:
            return
        self._camera_step = sim.step_index
        t, state = sim.t, sim.state
        rng = np.random.default_rng([seed, 2, sim.step_index])
        pixels = camera.render(state.position, state.quaternion, rng)
        cfg = camera.config
        frame = [(self._image, conv.image_to_msg(t, pixels, 'camera')),
                 (self._info, conv.camera_intrinsics_to_msg(
                     t, cfg.width, cfg.height, *cfg.intrinsics, 'camera'))]
        for publisher, msg in frame:
            publisher.publish(msg)
        # Part of this step's outputs: republished with them while the sim waits.
        self._sent.extend(frame)
