"""Field helpers the message families share (quaternions, 3-vectors, covariances, checks)."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Quaternion, Vector3
from sensor_msgs.msg import JointState

from quadftc_ros.wire.errors import MessageError


def _quaternion_msg(q) -> Quaternion:
    return Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3]))


def _quaternion_array(msg: Quaternion) -> np.ndarray:
    return np.array([msg.w, msg.x, msg.y, msg.z])


def _vector3(v) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _array3(msg) -> np.ndarray:
    return np.array([msg.x, msg.y, msg.z])


def _covariance36(matrix) -> list[float]:
    matrix = np.asarray(matrix, dtype=float).reshape(6, 6)
    return [float(v) for v in matrix.ravel()]


def _require_finite(what: str, *values) -> None:
    """MessageError unless every number in ``values`` (scalars or arrays) is finite."""
    for value in values:
        if not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise MessageError(f'non-finite {what}: {value}')


def _named_values(msg: JointState, field_name: str, names) -> dict[str, float]:
    values = getattr(msg, field_name)
    if len(values) != len(msg.name):
        raise MessageError(f'{field_name} has {len(values)} entries for {len(msg.name)} names')
    table = dict(zip(msg.name, values, strict=True))
    missing = [name for name in names if name not in table]
    if missing:
        raise MessageError(f'missing joint names {missing} (got {list(msg.name)})')
    return table
