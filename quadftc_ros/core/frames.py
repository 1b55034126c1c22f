"""Rotations between body FLU (`base_link`) and world ENU (`map`), REP-103.

Quaternions are stored scalar-first, [w, x, y, z], and rotate body vectors into the world:
v_map = R(q) v_body. Euler angles are Z-Y-X (yaw psi, pitch theta, roll phi) as in the
paper's Eq 1: R = Rz(psi) Ry(theta) Rx(phi).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    'quat_from_euler', 'euler_from_quat', 'rotation_matrix_from_quat',
    'rotation_matrix_from_euler', 'quat_multiply', 'quat_normalize',
    'euler_rates_from_body_rates', 'body_rates_from_euler_rates', 'wrap_angle', 'vector_norm',
    'map_to_body',
]


def wrap_angle(angle: float) -> float:
    """Wrap an angle to [-pi, pi) [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def vector_norm(values) -> float:
    """Euclidean norm of a short vector of floats, exactly as numpy.linalg.norm computes it.

    numpy takes sqrt(v . v) through BLAS ddot, whose summation (fused multiply-adds) can
    differ from a Python sum in the last bit; this keeps closed-form code bit-identical to
    the vector form it replaces.
    """
    v = np.array(values, dtype=float)
    return math.sqrt(v.dot(v))


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ZYX Euler angles [rad] -> unit quaternion [w, x, y, z] (body -> map)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return np.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])


def euler_from_quat(q) -> tuple[float, float, float]:
    """Unit quaternion [w, x, y, z] -> ZYX Euler angles (roll, pitch, yaw) [rad]."""
    w, x, y, z = (float(v) for v in q)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_pitch = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(sin_pitch)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def rotation_matrix_from_quat(q) -> np.ndarray:
    """Unit quaternion [w, x, y, z] -> 3x3 rotation matrix, body FLU -> map ENU."""
    w, x, y, z = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rotation_matrix_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ZYX Euler angles [rad] -> Rz(yaw) Ry(pitch) Rx(roll), body FLU -> map ENU."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product a * b of [w, x, y, z] quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def quat_normalize(q) -> np.ndarray:
    """Unit quaternion q / |q|; raises ValueError on a zero or non-finite quaternion."""
    q = np.asarray(q, dtype=float)
    norm = float(np.linalg.norm(q))
    if not math.isfinite(norm) or norm < 1e-12:
        raise ValueError(f'cannot normalise quaternion {q}')
    return q / norm


def euler_rates_from_body_rates(roll: float, pitch: float, body_rates) -> np.ndarray:
    """Body rates [p, q, r] [rad/s, FLU] -> Euler rates [phi_dot, theta_dot, psi_dot] [rad/s].

    The kinematics of MODEL.md (singular at pitch = +-90 deg).
    """
    p, q, r = (float(v) for v in body_rates)
    sr, cr = math.sin(roll), math.cos(roll)
    cp, tp = math.cos(pitch), math.tan(pitch)
    return np.array([
        p + (q * sr + r * cr) * tp,
        q * cr - r * sr,
        (q * sr + r * cr) / cp,
    ])


def body_rates_from_euler_rates(roll: float, pitch: float, euler_rates) -> np.ndarray:
    """Euler rates [phi_dot, theta_dot, psi_dot] [rad/s] -> body rates [p, q, r] [rad/s, FLU]."""
    droll, dpitch, dyaw = (float(v) for v in euler_rates)
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    return np.array([
        droll - sp * dyaw,
        cr * dpitch + sr * cp * dyaw,
        -sr * dpitch + cr * cp * dyaw,
    ])


def map_to_body(q, v) -> tuple[float, float, float]:
    """R(q)^T v: a map-frame vector [map] in body axes [base_link], as three floats.

    Closed form (the rows of R^T are the body axes expressed in the map); the one formula
    the sim's ground-truth twist is computed with (typed and wire encoders alike).
    """
    qw, qx, qy, qz = (float(c) for c in q)
    vx, vy, vz = (float(c) for c in v)
    return (((1 - 2 * (qy * qy + qz * qz)) * vx + 2 * (qx * qy + qw * qz) * vy
             + 2 * (qx * qz - qw * qy) * vz),
            (2 * (qx * qy - qw * qz) * vx + (1 - 2 * (qx * qx + qz * qz)) * vy
             + 2 * (qy * qz + qw * qx) * vz),
            (2 * (qx * qz + qw * qy) * vx + 2 * (qy * qz - qw * qx) * vy
             + (1 - 2 * (qx * qx + qy * qy)) * vz))
