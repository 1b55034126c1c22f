"""Per-message cost of the wire codec (quadftc_ros/wire) against the typed rclpy path.

For each per-step message of the graph, in one run:
  wire_encode_us   core type -> bytes with the codec
  typed_encode_us  conversions' builder + rclpy serialize_message
  wire_decode_us   bytes -> core type with the codec
  typed_decode_us  rclpy deserialize_message + conversions' reader
Each figure is the best of --repeats timings of about --target-ms of process CPU time each
[us per call]: the machine is shared, and CPU time and the minimum measure the code rather
than the neighbours. Run with OPENBLAS_NUM_THREADS=1 like the nodes.
"sim_outputs" encodes the sim's six per-step messages together (SimOutputEncoder.fill vs
SimOutputMessages.fill + six serialize_message) and decodes the EKF's four sensor messages
into one SensorSample; "stamp" only decodes (stamp_ns vs deserialize + the stamp).

Prints a table, then ONE JSON object as the last line: {message: {the four keys}}.
No DDS, no processes: `python bench/wire_codec.py [--repeats N] [--target-ms MS]`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import timeit
from collections.abc import Callable
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadftc_ros import wire  # noqa: E402
from quadftc_ros.core.frames import quat_from_euler  # noqa: E402
from quadftc_ros.core.types import (  # noqa: E402
    AttitudeSetpoint,
    EstimatedState,
    FaultEstimate,
    RateSetpoint,
    SensorSample,
    Setpoint,
    Wrench,
)
from quadftc_ros.nodes import msgs as conv  # noqa: E402


def _per_call_us(fn: Callable[[], object], repeats: int, target_s: float) -> float:
    """Best-of-``repeats`` process CPU time of one call [us]."""
    timer = timeit.Timer(fn, timer=time.process_time)
    single = max(timer.timeit(number=20) / 20, 1e-8)
    number = max(1, int(target_s / single))
    return min(timer.repeat(repeat=repeats, number=number)) / number * 1e6


def _cases(rng: np.random.Generator) -> dict[str, dict[str, Callable[[], object] | None]]:
    """Message name -> the four callables (None where a direction does not apply)."""
    t = 123.45
    q = quat_from_euler(0.1, -0.2, 0.7)
    est = EstimatedState(t=t, position=rng.normal(size=3), velocity=rng.normal(size=3),
                         euler=np.array([0.1, -0.2, 0.7]), euler_rates=rng.normal(size=3),
                         body_rates=rng.normal(size=3))
    speeds = rng.uniform(300.0, 600.0, 4)
    rate = RateSetpoint(t=t, body_rates=rng.normal(size=3), thrust=15.7,
                        thrust_direction=np.array([0.0, 0.6, 0.8]))
    attitude = AttitudeSetpoint(t=t, euler=rng.normal(size=3) * 0.1, thrust=15.7,
                                euler_rates_ff=rng.normal(size=3) * 0.1)
    setpoint = Setpoint(t=t, position=rng.normal(size=3), velocity=rng.normal(size=3),
                        acceleration=rng.normal(size=3), yaw=0.7, yaw_rate=0.05)
    fault = FaultEstimate(t=t)
    fault.effectiveness[1], fault.detected[1], fault.detected_at[1] = 0.6, True, 100.0
    wrench = Wrench(t=t, thrust=15.7, torque=rng.normal(size=3) * 0.01)
    sample = SensorSample(t, rng.normal(size=3), rng.normal(size=3), q, rng.normal(size=3),
                          rng.normal(size=3), speeds)
    truth = (rng.normal(size=3), rng.normal(size=3), q, rng.normal(size=3), speeds)
    encoder, messages = wire.SimOutputEncoder(1e-5, 1e-3, 1e-4), conv.SimOutputMessages(
        1e-5, 1e-3, 1e-4)

    def typed_fill() -> list[bytes]:
        messages.fill(t, sample, *truth)
        return [serialize_message(m) for m in (messages.imu, messages.position,
                                                messages.velocity, messages.motor_speeds,
                                                messages.clock, messages.ground_truth)]

    sensors = encoder.fill(t, sample, *truth)[:4]
    sensor_types = (Imu, PointStamped, Vector3Stamped, JointState)

    def typed_sensors() -> SensorSample:
        return conv.sensor_sample_from_msgs(*(deserialize_message(d, k) for d, k in
                                              zip(sensors, sensor_types, strict=True)))

    def pair(wire_encode, typed_build, wire_decode, typed_read, msg_type):
        data = wire_encode()
        return {'wire_encode': wire_encode,
                'typed_encode': lambda: serialize_message(typed_build()),
                'wire_decode': lambda: wire_decode(data),
                'typed_decode': lambda: typed_read(deserialize_message(data, msg_type))}

    odometry = wire.estimated_state_to_odometry(est)
    return {
        'odometry': pair(lambda: wire.estimated_state_to_odometry(est),
                         lambda: conv.estimated_state_to_msg(est),
                         wire.odometry_to_estimated_state, conv.estimated_state_from_msg,
                         Odometry),
        'motor_command': pair(lambda: wire.joint_state_from_speeds(t, speeds),
                              lambda: conv.motor_speeds_to_msg(t, speeds),
                              wire.speeds_from_joint_state, conv.motor_speeds_from_msg,
                              JointState),
        'rate_setpoint': pair(lambda: wire.rate_setpoint_to_msg(rate),
                              lambda: conv.rate_setpoint_to_msg(rate),
                              wire.rate_setpoint_from_msg, conv.rate_setpoint_from_msg,
                              JointState),
        'attitude_setpoint': pair(lambda: wire.attitude_setpoint_to_msg(attitude),
                                  lambda: conv.attitude_setpoint_to_msg(attitude),
                                  wire.attitude_setpoint_from_msg,
                                  conv.attitude_setpoint_from_msg, JointState),
        'trajectory_setpoint': pair(lambda: wire.setpoint_to_trajectory(setpoint),
                                    lambda: conv.setpoint_to_msg(setpoint),
                                    wire.trajectory_to_setpoint, conv.setpoint_from_msg,
                                    MultiDOFJointTrajectory),
        'fault_status': pair(lambda: wire.fault_estimate_to_diagnostics(fault),
                             lambda: conv.fault_estimate_to_msg(fault),
                             wire.diagnostics_to_fault_estimate,
                             conv.fault_estimate_from_msg, DiagnosticArray),
        'wrench': pair(lambda: wire.wrench_to_msg(wrench), lambda: conv.wrench_to_msg(wrench),
                       wire.wrench_from_msg, conv.wrench_from_msg, WrenchStamped),
        'sim_outputs': {'wire_encode': lambda: encoder.fill(t, sample, *truth),
                        'typed_encode': typed_fill,
                        'wire_decode': lambda: wire.sensor_sample_from_msgs(*sensors),
                        'typed_decode': typed_sensors},
        'stamp': {'wire_encode': None, 'typed_encode': None,
                  'wire_decode': lambda: wire.stamp_ns(odometry),
                  'typed_decode': lambda: conv.nanoseconds_from_msg(
                      deserialize_message(odometry, Odometry).header.stamp)},
    }


def main(argv: list[str] | None = None) -> None:
    """Time every case and print the table and the JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=5, help='timings per figure (best kept)')
    parser.add_argument('--target-ms', type=float, default=20.0, help='length of one timing')
    args = parser.parse_args(argv)
    results: dict[str, dict[str, float | None]] = {}
    for name, case in _cases(np.random.default_rng(0)).items():
        results[name] = {f'{key}_us': None if fn is None else
                         round(_per_call_us(fn, args.repeats, args.target_ms * 1e-3), 2)
                         for key, fn in case.items()}
        row = results[name]
        print(f'{name:20s} ' + '  '.join(
            f'{key[:-3]} {"-" if value is None else f"{value:7.2f}"}'
            for key, value in row.items()), flush=True)
    print(json.dumps(results))


if __name__ == '__main__':
    main()
