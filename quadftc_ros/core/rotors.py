"""Rotor geometry and the generalised inputs of the paper's Eq 7 (and its inverse, Eq 8).

Convention (project's, FLU body frame, '+' configuration): motor 1 at +x (front), motor 2
at +y (left), motor 3 at -x (rear), motor 4 at -y (right); motors 1 and 3 spin clockwise
seen from above, 2 and 4 counter-clockwise. With thrusts T_i [N]:

    u_z = T1 + T2 + T3 + T4            [N]
    u_phi = l (T2 - T4)                [N m]  (roll torque about +x)
    u_theta = l (T3 - T1)              [N m]  (pitch torque about +y)
    u_psi = k (T1 + T3 - T2 - T4)      [N m]  (yaw reaction torque about +z)

So a thrust loss on motor 2 rolls the vehicle negative (dp < 0), on motor 4 positive,
on motor 1 pitches it positive (dq > 0), on motor 3 negative. The paper's Table 2 has the
opposite signs; no right-handed body frame makes it agree with Eq 7, the likely cause is
Eq 49 taking Eq 48's p_k - p_(k+1) as the change (docs/paper.md, "F3. The signs of Table 2").
"""

from __future__ import annotations

import numpy as np

from quadftc_ros.core.airframe import Airframe

__all__ = ['MOTOR_COUNT', 'MOTOR_NAMES', 'SPIN_DIRECTIONS', 'allocation_matrix',
           'wrench_from_thrusts', 'thrusts_from_wrench']

MOTOR_COUNT = 4
#: Joint names used on /sim/motor_speeds and /control/motor_command (GRAPH.md, Fixed).
MOTOR_NAMES = ('motor_1', 'motor_2', 'motor_3', 'motor_4')
#: +1 for clockwise seen from above (reaction torque +z), -1 for counter-clockwise.
SPIN_DIRECTIONS = np.array([1.0, -1.0, 1.0, -1.0])


def allocation_matrix(airframe: Airframe) -> np.ndarray:
    """4x4 matrix A with [u_z, u_phi, u_theta, u_psi] = A @ [T1, T2, T3, T4] (Eq 7)."""
    length = airframe.arm_length
    k = airframe.torque_to_thrust_ratio
    return np.array([
        [1.0, 1.0, 1.0, 1.0],
        [0.0, length, 0.0, -length],
        [-length, 0.0, length, 0.0],
        [k, -k, k, -k],
    ])


def wrench_from_thrusts(airframe: Airframe, thrusts) -> np.ndarray:
    """Eq 7: rotor thrusts [N] -> [u_z N, u_phi N m, u_theta N m, u_psi N m]."""
    return allocation_matrix(airframe) @ np.asarray(thrusts, dtype=float)


def thrusts_from_wrench(airframe: Airframe, wrench) -> np.ndarray:
    """Eq 8 (the exact inverse of Eq 7): [u_z, u_phi, u_theta, u_psi] -> thrusts [N].

    No limits are applied here; core/mixer.py adds saturation and fault awareness.
    """
    length = airframe.arm_length
    k = airframe.torque_to_thrust_ratio
    u_z, u_phi, u_theta, u_psi = (float(v) for v in wrench)
    return np.array([
        u_z / 4.0 - u_theta / (2.0 * length) + u_psi / (4.0 * k),
        u_z / 4.0 + u_phi / (2.0 * length) - u_psi / (4.0 * k),
        u_z / 4.0 + u_theta / (2.0 * length) + u_psi / (4.0 * k),
        u_z / 4.0 - u_phi / (2.0 * length) - u_psi / (4.0 * k),
    ])
