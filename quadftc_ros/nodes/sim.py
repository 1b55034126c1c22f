"""The `sim` node: the airframe simulator on DDS, and the graph's clock (docs/simulator.md).

The node decides when to step (core/sim_session.py) and handles parameters and /sim/reset;
what goes out each step is nodes/sim_outputs.py.

Size: over ~150 lines for the stepping handshake (lockstep, realtime, /sim/reset, live
parameters); physics in core/, outputs in nodes/sim_outputs.py.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from quadftc_ros import wire
from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.sim_session import SimSession
from quadftc_ros.core.simulator import Simulator
from quadftc_ros.core.step_sync import step_index
from quadftc_ros.core.world import load_world
from quadftc_ros.nodes.common import declare_parameters, run_node, step_input_qos
from quadftc_ros.nodes.sim_outputs import SimOutputs
from quadftc_ros.nodes.sim_params import (
    LIVE_PARAMETERS,
    SIM_PARAMETERS,
    WIND_PARAMETERS,
    camera_from_parameters,
    check_sim_parameters,
    sim_config_from_parameters,
)
from quadftc_ros.nodes.writer_check import CHECK_PERIOD_S, WriterCheck

__all__ = ['SimNode', 'main']


def _warm_up(config, airframe) -> None:
    """One step of a scratch simulator, so that the first real step costs what every step does.

    The period integrator is numba-compiled and loaded from its cache at its first call:
    about 0.25 s on this machine (LLVM set-up included). Paid in the first realtime step it
    was a 243 ms overrun at t = 0.01 s and, with SCHED_FIFO, a start-up FAILSAFE ('no
    motor_command for 0.26 s'); paid here, before the graph starts, it costs nothing. The
    scratch simulator has its own state and random generator: the real one is untouched.
    """
    scratch = Simulator(config, airframe)
    scratch.step(scratch.motor_command)


class SimNode(Node):
    """Publishes the simulated vehicle's outputs each step; steps on motor commands."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__('sim', **node_options)
        self._values = declare_parameters(self, SIM_PARAMETERS, self._on_parameters)
        self._airframe = load_airframe(self._values['airframe_file'] or None, 'truth')
        self._world = load_world(self._values['world'])
        self._camera = camera_from_parameters(self._values, self._world)
        simulator = Simulator(sim_config_from_parameters(self._values, self._world.ground_z),
                              self._airframe)
        _warm_up(sim_config_from_parameters(self._values, self._world.ground_z),
                 self._airframe)
        self._initial_loss = list(self._values['motor_loss'])
        simulator.set_motor_loss(self._initial_loss)
        self._session = SimSession(simulator, self._values['mode'],
                                   self._values['step_timeout'], self._values['paused'],
                                   self._values['end_time'])
        self._session.watch_world(self._world, self._airframe.body_radius)
        self._out = SimOutputs(self)
        # Newest command only in realtime (mode is read-only: fixed at start-up).
        self.create_subscription(JointState, '/control/motor_command', self._on_command,
                                 step_input_qos(self._values['mode'] == 'lockstep'), raw=True)
        self.create_service(Trigger, '/sim/reset', self._on_reset)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Who publishes the motor commands (only the rate controller may), twice a second.
        self._writers = WriterCheck(self, ['/control/motor_command'])
        self.create_timer(CHECK_PERIOD_S, self._check_writers, clock=self._steady)
        self._episode = 0
        self._timer = None
        self._pace_timer = None
        self._make_timers()
        self._out.make_messages(self._session)
        self._out.publish_episode(self._session.step_index)  # first step of the episode
        if not self._session.paused:
            self._publish_step()
        # Started paused (the runner does so), step 0 goes out only at the release, when
        # every subscriber is matched: nobody can miss the first step, so runs repeat.

    # --- stepping -----------------------------------------------------------------------------
    def _on_command(self, data: bytes) -> None:
        try:
            _, speeds = wire.speeds_from_joint_state(data)
            step = step_index(wire.stamp_ns(data), self._session.simulator.output_period)
        except wire.MessageError as error:
            self._session.on_command(-1, [float('nan')] * 4)
            self.get_logger().warning(f'ignored motor command: {error}',
                                      throttle_duration_sec=1.0)
            return
        if self._session.on_command(step, speeds, time.monotonic()):
            self._publish_step()

    def _on_timer(self) -> None:
        now = time.monotonic()
        timeouts = self._session.timeouts
        if self._session.poll(now):
            if self._session.timeouts > timeouts:
                self.get_logger().warning(
                    f'lockstep: no motor command for step {self._session.step_index - 1} '
                    f'within {self._session.step_timeout:g} s; stepped with the last one')
            self._publish_step()
        elif self._out.step_published and \
                now - self._out.last_publish >= self._values['republish_period']:
            # Still waiting: step k's outputs again (same stamp) for late joiners.
            self._out.republish(self._session, self._camera, self._values['seed'])

    def _publish_step(self) -> None:
        values = self._values
        self._out.publish_step(self._session, self._camera, values['seed'],
                               values['status_period'], self._episode)
        self._session.outputs_published(self._out.last_publish)

    def _check_writers(self) -> None:
        """A foreign motor-command publisher: logged and in /sim/status at once."""
        if not self._writers.check():
            return
        self._session.foreign_publishers = self._writers.text()
        if self._session.foreign_publishers:
            self.get_logger().error(f'foreign publisher {self._session.foreign_publishers}: '
                                    'its commands cannot be told from the genuine ones')
        self._publish_status()

    def _publish_status(self) -> None:
        self._out.publish_status(self._session, self._episode)

    # --- services and parameters ----------------------------------------------------------------
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        """Back to the scenario's initial state; sim time keeps running (never jumps back)."""
        del request
        old = self._session.simulator
        try:
            world = load_world(self._values['world'])
            simulator = Simulator(sim_config_from_parameters(self._values, world.ground_z),
                                  self._airframe)
            self._world, self._camera = world, camera_from_parameters(self._values, world)
        except ValueError as error:
            response.success, response.message = False, str(error)
            return response
        simulator.reset(start_step=self._session.next_episode_start())
        self._session.simulator = simulator
        # The injected loss goes back to its start-up value (and the parameter with it).
        self.set_parameters([Parameter('motor_loss', value=self._initial_loss)])
        self._session.restart()
        self._session.watch_world(self._world, self._airframe.body_radius)
        self._episode += 1
        self._out.publish_episode(simulator.step_index)  # first step of the new episode
        self._out.restart()
        self._out.make_messages(self._session)
        self._publish_step()
        response.success, response.message = True, f'episode {self._episode} at t={old.t:g} s'
        return response

    def _on_parameters(self, changes: dict[str, Any]) -> str | None:
        """Validate a parameter change as a whole; apply live ones, keep the rest for reset.

        ``mode`` never gets here: it is read-only (sim_params.py), refused by rclpy.
        """
        candidate = {**self._values, **changes}
        try:
            # The same rule the runner applies to a scenario's overrides before a launch.
            _, airframe = check_sim_parameters(candidate, changes, self._world)
        except ValueError as error:
            return str(error)
        session = self._session
        if 'airframe_file' in changes:
            self._airframe = airframe
        if 'motor_loss' in changes:
            session.simulator.set_motor_loss(list(changes['motor_loss']))
        if set(WIND_PARAMETERS) & changes.keys():
            # Checked whole above (the candidate's WindConfig): this cannot raise.
            session.simulator.set_wind(candidate['wind_speed'],
                                       candidate['wind_direction_deg'],
                                       candidate['turbulence'])
        if 'step_timeout' in changes:
            session.set_step_timeout(changes['step_timeout'])
        if 'end_time' in changes and session.set_end_time(changes['end_time']):
            self._publish_step()  # a held last step's command came: on to the next
        self._values = candidate
        if {'republish_period', 'step_timeout'} & changes.keys():
            self._make_timers()
        if 'paused' in changes:
            if changes['paused']:
                session.paused = True
            elif session.release() or not self._out.step_published:
                self._publish_step()
            else:
                # The lockstep wait for this step starts at the release, not at the pause.
                session.outputs_published(time.monotonic())
        if {'motor_loss', 'paused'} & changes.keys():
            self._publish_status()  # an event: tell the supervisor and runner at once
        deferred = sorted(set(changes) - set(LIVE_PARAMETERS))
        if deferred:
            self.get_logger().info(f'{deferred} take effect at the next /sim/reset')
        return None

    def _make_timers(self) -> None:
        """A steady-clock poll timer (republish, timeouts) and, in realtime, the pacer."""
        for timer in (self._timer, self._pace_timer):
            if timer is not None:
                self.destroy_timer(timer)
        values = self._values
        poll = min(values['republish_period'], values['step_timeout'] / 4.0)
        self._timer = self.create_timer(poll, self._on_timer, clock=self._steady)
        self._pace_timer = None
        if values['mode'] == 'realtime':
            period = self._session.simulator.output_period / 4.0
            self._pace_timer = self.create_timer(period, self._on_timer, clock=self._steady)


def main(args=None) -> int:
    """Entry point of `ros2 run quadftc_ros sim`."""
    return run_node(SimNode, args)


if __name__ == '__main__':
    sys.exit(main())
