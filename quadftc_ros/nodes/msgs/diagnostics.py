"""Key/value status <-> DiagnosticArray, the mode text <-> std_msgs/String."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from quadftc_ros.nodes.msgs.stamps import time_to_msg

__all__ = ['key_values_to_msg', 'key_values_from_msg', 'mode_to_msg']


def key_values_to_msg(t: float, name: str, level: int, message: str,
                      values: dict, hardware_id: str = '') -> DiagnosticArray:
    """One DiagnosticStatus holding ``values`` as KeyValues (floats written with repr)."""
    status = DiagnosticStatus(level=bytes([int(level)]), name=name, message=message,
                              hardware_id=hardware_id or name)
    status.values = [KeyValue(key=str(key), value=repr(value) if isinstance(value, float)
                              else str(value)) for key, value in values.items()]
    msg = DiagnosticArray()
    msg.header.stamp = time_to_msg(t)
    msg.status = [status]
    return msg


def key_values_from_msg(msg: DiagnosticArray, name: str) -> dict[str, str]:
    """The KeyValues of the status called ``name`` (empty dict when absent)."""
    for status in msg.status:
        if status.name == name:
            return {kv.key: kv.value for kv in status.values}
    return {}


def mode_to_msg(text: str):
    """'MODE: reason' -> std_msgs/String (/aela/mode)."""
    from std_msgs.msg import String

    return String(data=str(text))
