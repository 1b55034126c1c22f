"""FaultEstimate <-> diagnostic_msgs/DiagnosticArray (/fdi/status, GRAPH.md Fixed)."""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from quadftc_ros.core.rotors import MOTOR_NAMES
from quadftc_ros.core.types import FaultEstimate
from quadftc_ros.nodes.msgs.stamps import time_from_msg, time_to_msg
from quadftc_ros.wire.decode import finite_float
from quadftc_ros.wire.errors import MessageError

__all__ = ['fault_estimate_to_msg', 'fault_estimate_from_msg']


def fault_estimate_to_msg(fault: FaultEstimate, hardware_id: str = 'quadftc_fdi',
                          extra: tuple[tuple[str, str], ...] = ()) -> DiagnosticArray:
    """FaultEstimate -> DiagnosticArray, one status per motor (GRAPH.md, Fixed).

    Level: OK when healthy, WARN when a fault is detected with loss below 50 %, ERROR above
    (the vehicle must give up yaw). Keys: effectiveness, estimated_loss, detected_at (only
    once detected, sim seconds), then the ``extra`` (key, value) pairs (the FDI's input
    timing) in every status.
    """
    msg = DiagnosticArray()
    msg.header.stamp = time_to_msg(fault.t)
    for index, name in enumerate(MOTOR_NAMES):
        status = DiagnosticStatus()
        status.name = name
        status.hardware_id = hardware_id
        effectiveness = float(fault.effectiveness[index])
        loss = 1.0 - effectiveness
        if not fault.detected[index]:
            status.level = DiagnosticStatus.OK
            status.message = 'healthy'
        elif loss <= 0.5:
            status.level = DiagnosticStatus.WARN
            status.message = f'partial thrust loss {100.0 * loss:.1f} %'
        else:
            status.level = DiagnosticStatus.ERROR
            status.message = f'severe thrust loss {100.0 * loss:.1f} %'
        status.values = [KeyValue(key='effectiveness', value=f'{effectiveness:.6f}'),
                         KeyValue(key='estimated_loss', value=f'{loss:.6f}')]
        if fault.detected[index] and math.isfinite(float(fault.detected_at[index])):
            status.values.append(KeyValue(key='detected_at',
                                          value=f'{float(fault.detected_at[index]):.6f}'))
        status.values.extend(KeyValue(key=key, value=value) for key, value in extra)
        msg.status.append(status)
    return msg


def _finite_value(values: dict[str, str], key: str, status_name: str,
                  default: str | None = None) -> float:
    """A KeyValue's value as a finite float, or MessageError naming the status and key."""
    return finite_float(values.get(key, default), key, status_name)


def fault_estimate_from_msg(msg: DiagnosticArray) -> FaultEstimate:
    """/fdi/status -> FaultEstimate (statuses matched by name; unknown names ignored)."""
    fault = FaultEstimate(t=time_from_msg(msg.header.stamp))
    found = 0
    for status in msg.status:
        if status.name not in MOTOR_NAMES:
            continue
        index = MOTOR_NAMES.index(status.name)
        values = {kv.key: kv.value for kv in status.values}
        effectiveness = _finite_value(values, 'effectiveness', status.name, default='1.0')
        fault.effectiveness[index] = min(1.0, max(0.0, effectiveness))
        fault.detected[index] = status.level != DiagnosticStatus.OK
        if 'detected_at' in values:
            fault.detected_at[index] = _finite_value(values, 'detected_at', status.name)
        found += 1
    if found != len(MOTOR_NAMES):
        raise MessageError(f'/fdi/status carries {found} of {len(MOTOR_NAMES)} motors')
    return fault
