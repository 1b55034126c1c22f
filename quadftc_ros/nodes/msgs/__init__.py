"""Message <-> core-type conversions, one module per message family (numpy meets msgs here).

Why a package named ``msgs`` (was the 830-line ``nodes/conversions.py``): each module
holds one message family and its readers and builders, so a node imports the family it
publishes; the package re-exports every public name for callers that use several.

Modules: ``stamps`` (builtin_interfaces/Time), ``state`` (Odometry, motor-speed
JointState), ``sensors`` (Imu, PointStamped, Vector3Stamped -> SensorSample), ``control``
(wrench, rate/attitude setpoints, position setpoint), ``fault`` (/fdi/status),
``diagnostics`` (key/value DiagnosticArray, the mode String), ``camera`` (Image,
CameraInfo), ``sim_step`` (the sim's per-step messages refilled in place). QoS <-> rosbag2
dicts live in quadftc_ros/bag/qos.py, the supervisor's RViz markers in
nodes/supervisor_markers.py. The hot path does not come here: quadftc_ros/wire/ encodes
and decodes the per-step messages' bytes and is tested equal to these functions.

Naming rule: ``x_to_msg`` builds a message from x, ``x_from_msg`` reads x back, where x is
the core value (``estimated_state_to_msg(state) -> Odometry``,
``estimated_state_from_msg(msg) -> EstimatedState``). Old name -> new name:

======================================  ========================================
nodes/conversions.py                    nodes/msgs/
======================================  ========================================
stamp_from_time                         stamps.time_to_msg
time_from_stamp                         stamps.time_from_msg
stamp_nanoseconds                       stamps.nanoseconds_from_msg
step_from_stamp                         stamps.step_from_msg
joint_state_from_speeds                 state.motor_speeds_to_msg
speeds_from_joint_state                 state.motor_speeds_from_msg
odometry_from_state                     state.state_to_msg
state_from_odometry                     state.state_from_msg
estimated_state_to_odometry             state.estimated_state_to_msg
odometry_to_estimated_state             state.estimated_state_from_msg
imu_from_sample                         sensors.imu_to_msg
point_stamped                           sensors.position_to_msg
vector3_stamped                         sensors.velocity_to_msg
sensor_sample_from_msgs                 sensors.sensor_sample_from_msgs
wrench_to_msg / wrench_from_msg         control.(same)
rate_setpoint_to_msg / _from_msg        control.(same)
attitude_setpoint_to_msg / _from_msg    control.(same)
setpoint_to_trajectory                  control.setpoint_to_msg
trajectory_to_setpoint                  control.setpoint_from_msg
fault_estimate_to_diagnostics           fault.fault_estimate_to_msg
diagnostics_to_fault_estimate           fault.fault_estimate_from_msg
key_values_to_diagnostics               diagnostics.key_values_to_msg
diagnostics_to_key_values               diagnostics.key_values_from_msg
mode_to_msg                             diagnostics.mode_to_msg
image_from_array                        camera.image_to_msg
array_from_image                        camera.image_from_msg
camera_info_from_intrinsics             camera.camera_intrinsics_to_msg
camera_model_from_info                  camera.camera_model_from_msg
SimOutputMessages                       sim_step.SimOutputMessages
qos_to_profile_dict / qos_from_...      quadftc_ros.bag.qos.(same)
aela_markers                            nodes.supervisor_markers.aela_markers
body_rates_from_euler_rates, ...        (no re-export: import core.frames)
======================================  ========================================

The wire codec (quadftc_ros/wire/) kept its names: its functions are named as the left
column, each the namesake of the function on the right.

Stamps are exact: sim time t [s] <-> builtin_interfaces/Time via integer nanoseconds, so
that a lockstep step index k = round(t / Ts) survives the round trip.

Frames: builders write, and readers require, the frames of quadftc_ros/wire/names.py
(``FRAMES``, ``CHILD_FRAMES``: REP-103 ``map`` and ``base_link``), the same table the wire
codec uses; a message in another frame is a MessageError (names.frame_error) checked
before anything else in it.
"""

from quadftc_ros.nodes.msgs.camera import (
    camera_intrinsics_to_msg,
    camera_model_from_msg,
    image_from_msg,
    image_to_msg,
)
from quadftc_ros.nodes.msgs.control import (
    ATTITUDE_SETPOINT_NAMES,
    RATE_SETPOINT_NAMES,
    SETPOINT_JOINTS,
    THRUST_DIRECTION_NAMES,
    attitude_setpoint_from_msg,
    attitude_setpoint_to_msg,
    rate_setpoint_from_msg,
    rate_setpoint_to_msg,
    setpoint_from_msg,
    setpoint_to_msg,
    wrench_from_msg,
    wrench_to_msg,
)
from quadftc_ros.nodes.msgs.diagnostics import key_values_from_msg, key_values_to_msg, mode_to_msg
from quadftc_ros.nodes.msgs.fault import fault_estimate_from_msg, fault_estimate_to_msg
from quadftc_ros.nodes.msgs.sensors import (
    imu_to_msg,
    position_to_msg,
    sensor_sample_from_msgs,
    velocity_to_msg,
)
from quadftc_ros.nodes.msgs.sim_step import SimOutputMessages
from quadftc_ros.nodes.msgs.stamps import (
    NANOSECONDS_PER_SECOND,
    nanoseconds_from_msg,
    step_from_msg,
    time_from_msg,
    time_to_msg,
)
from quadftc_ros.nodes.msgs.state import (
    estimated_state_from_msg,
    estimated_state_to_msg,
    motor_speeds_from_msg,
    motor_speeds_to_msg,
    state_from_msg,
    state_to_msg,
)
from quadftc_ros.wire.errors import MessageError

__all__ = [
    'ATTITUDE_SETPOINT_NAMES', 'MessageError', 'NANOSECONDS_PER_SECOND', 'RATE_SETPOINT_NAMES',
    'SETPOINT_JOINTS', 'SimOutputMessages', 'THRUST_DIRECTION_NAMES',
    'attitude_setpoint_from_msg', 'attitude_setpoint_to_msg', 'camera_intrinsics_to_msg',
    'camera_model_from_msg', 'estimated_state_from_msg', 'estimated_state_to_msg',
    'fault_estimate_from_msg', 'fault_estimate_to_msg', 'image_from_msg', 'image_to_msg',
    'imu_to_msg', 'key_values_from_msg', 'key_values_to_msg', 'mode_to_msg',
    'motor_speeds_from_msg', 'motor_speeds_to_msg', 'nanoseconds_from_msg', 'position_to_msg',
    'rate_setpoint_from_msg', 'rate_setpoint_to_msg', 'sensor_sample_from_msgs',
    'setpoint_from_msg', 'setpoint_to_msg', 'state_from_msg', 'state_to_msg', 'step_from_msg',
    'time_from_msg', 'time_to_msg', 'velocity_to_msg', 'wrench_from_msg', 'wrench_to_msg',
]
