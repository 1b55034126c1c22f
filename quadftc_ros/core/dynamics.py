"""Rigid-body dynamics of the quadcopter (paper Eqs 1-4, 7, 9-10) and one RK4 step.

The state is a flat tuple of 13 floats, in this order:

    x = (px, py, pz,  vx, vy, vz,  qw, qx, qy, qz,  p, q, r)

position [m, map ENU], velocity [m/s, map ENU], attitude quaternion [w, x, y, z] body FLU ->
map, body rates [rad/s, base_link FLU]. The attitude is a quaternion internally (no gimbal
lock); Euler angles exist only for outputs (core/frames.py).

Everything here is plain Python float math on tuples: a numpy operation on a 3- or 4-vector
costs about 1 us, the whole derivative below about 2 us, which is what makes the simulator
run at > 100 x real time.

Model choices (see docs/simulator.md):
- Translational drag is linear, -k v in the world frame (Eq 1 as printed).
- Rotational drag is written p|p| where the paper prints p^2, so that it always opposes the
  motion (p^2 would accelerate a negative roll rate).
- Gyroscopic term with Omega = Omega1 - Omega2 + Omega3 - Omega4 [rad/s] (Eq 3): motors 1, 3
  spin clockwise seen from above, so the rotors' angular momentum is -J_T Omega along body z
  and -omega x h gives +J_T q Omega / Ixx on p_dot and -J_T p Omega / Iyy on q_dot, the
  paper's signs. The reaction to rotor acceleration (J_T Omega_dot) is neglected, as in the
  paper.
- Rotor fault (Eqs 9-10): T_i = (1 - f_i) b Omega_i^2 and Q_i = (1 - f_i) d Omega_i^2, acting
  at once (a propeller fault bypasses the motor lag).
- Wind (the ``*_air`` functions, used only when a wind is configured, core/wind.py): the
  drag acts on the air velocity, -k (v - w), and each rotor's thrust gets the first-order
  inflow correction of blade-element momentum theory, T_i = (1 - f_i) max(0, b Omega_i^2 -
  k_v Omega_i a_i), a_i the axial (body z) air velocity at rotor i: the vehicle's velocity
  minus the wind, plus the rotation omega x r_i, minus the vertical-gust gradient across the
  rotor plane. Without wind the plain functions run, so still air is today's model to the bit.
"""

from __future__ import annotations

import math
import types
from collections.abc import Sequence
from typing import NamedTuple

from quadftc_ros.core.airframe import Airframe

__all__ = ['STATE_SIZE', 'DynamicsParams', 'params_from_airframe', 'rotor_inputs',
           'derivative', 'rk4_step', 'normalize_state', 'integrate_period',
           'period_integrator', 'period_integrator_air', 'air_thrusts', 'rk4_step_air',
           'integrate_period_air',
           'derivative_air']

#: Length of the flat state tuple.
STATE_SIZE = 13

State = tuple[float, ...]
#: Generalised inputs w = (u_z [N], u_phi [N m], u_theta [N m], u_psi [N m], Omega [rad/s]).
Inputs = tuple[float, float, float, float, float]


class DynamicsParams(NamedTuple):
    """Airframe constants pre-combined for the derivative (all SI, rotor speeds in rad/s)."""

    inv_mass: float        # 1/m [1/kg]
    gravity: float         # g [m/s^2]
    drag_x: float          # kx/m [1/s]
    drag_y: float          # ky/m [1/s]
    drag_z: float          # kz/m [1/s]
    cross_x: float         # (Iyy - Izz)/Ixx [-]
    cross_y: float         # (Izz - Ixx)/Iyy [-]
    cross_z: float         # (Ixx - Iyy)/Izz [-]
    inv_ixx: float         # 1/Ixx [1/(kg m^2)]
    inv_iyy: float
    inv_izz: float
    gyro_x: float          # J_T/Ixx [-]
    gyro_y: float          # J_T/Iyy [-]
    rot_drag_x: float      # k_phi/Ixx [1/rad]
    rot_drag_y: float      # k_theta/Iyy
    rot_drag_z: float      # k_psi/Izz
    thrust_coefficient: float   # b [N/(rad/s)^2]
    arm_length: float           # l [m]
    torque_ratio: float         # k = d/b [m]


def params_from_airframe(airframe: Airframe) -> DynamicsParams:
    """Pre-combine an Airframe's Table 1 values for :func:`derivative`."""
    ixx, iyy, izz = airframe.inertia
    kx, ky, kz = airframe.translational_drag
    kphi, ktheta, kpsi = airframe.rotational_drag
    m = airframe.mass
    jt = airframe.rotor_inertia
    return DynamicsParams(
        inv_mass=1.0 / m, gravity=airframe.gravity,
        drag_x=kx / m, drag_y=ky / m, drag_z=kz / m,
        cross_x=(iyy - izz) / ixx, cross_y=(izz - ixx) / iyy, cross_z=(ixx - iyy) / izz,
        inv_ixx=1.0 / ixx, inv_iyy=1.0 / iyy, inv_izz=1.0 / izz,
        gyro_x=jt / ixx, gyro_y=jt / iyy,
        rot_drag_x=kphi / ixx, rot_drag_y=ktheta / iyy, rot_drag_z=kpsi / izz,
        thrust_coefficient=airframe.thrust_coefficient, arm_length=airframe.arm_length,
        torque_ratio=airframe.torque_to_thrust_ratio,
    )


def rotor_inputs(params: DynamicsParams, speeds: Sequence[float],
                 effectiveness: Sequence[float]) -> Inputs:
    """Rotor speeds -> generalised inputs (Eqs 5-7 with the fault of Eqs 9-10).

    Args:
        params: from :func:`params_from_airframe`.
        speeds: Omega_1..4 [rad/s], >= 0.
        effectiveness: 1 - f_i per rotor [-] (f_i the loss).

    Returns:
        (u_z [N], u_phi [N m], u_theta [N m], u_psi [N m], Omega [rad/s]) with
        u_z = sum T_i, u_phi = l (T2 - T4), u_theta = l (T3 - T1),
        u_psi = k (T1 + T3 - T2 - T4), Omega = Omega1 - Omega2 + Omega3 - Omega4.

    """
    w1, w2, w3, w4 = speeds
    e1, e2, e3, e4 = effectiveness
    b = params.thrust_coefficient
    t1 = e1 * b * w1 * w1
    t2 = e2 * b * w2 * w2
    t3 = e3 * b * w3 * w3
    t4 = e4 * b * w4 * w4
    arm = params.arm_length
    return (t1 + t2 + t3 + t4, arm * (t2 - t4), arm * (t3 - t1),
            params.torque_ratio * (t1 + t3 - t2 - t4), w1 - w2 + w3 - w4)


def _rates(params: DynamicsParams, vx: float, vy: float, vz: float, qw: float, qx: float,
           qy: float, qz: float, p: float, q: float, r: float,
           w: Sequence[float]) -> tuple[float, ...]:
    """Derivatives of (v, q, omega): everything in the state derivative but p_dot = v."""
    (inv_m, g, kxm, kym, kzm, cx, cy, cz, iix, iiy, iiz, jx, jy, dx, dy, dz,
     _b, _l, _k) = params
    u_z, u_phi, u_theta, u_psi, omega = w
    a = u_z * inv_m
    # Body z axis expressed in the map: the third column of R(q) in Eq 1.
    return (
        a * 2.0 * (qx * qz + qw * qy) - kxm * vx,
        a * 2.0 * (qy * qz - qw * qx) - kym * vy,
        a * (1.0 - 2.0 * (qx * qx + qy * qy)) - g - kzm * vz,
        -0.5 * (qx * p + qy * q + qz * r),
        0.5 * (qw * p + qy * r - qz * q),
        0.5 * (qw * q + qz * p - qx * r),
        0.5 * (qw * r + qx * q - qy * p),
        cx * q * r + u_phi * iix + jx * q * omega - dx * p * abs(p),
        cy * p * r + u_theta * iiy - jy * p * omega - dy * q * abs(q),
        cz * p * q + u_psi * iiz - dz * r * abs(r),
    )


def rk4_step(params: DynamicsParams, x: Sequence[float], h: float, w_start: Sequence[float],
             w_mid: Sequence[float], w_end: Sequence[float]) -> State:
    """One classical 4th-order Runge-Kutta step of length h [s], quaternion renormalised.

    The inputs are time-varying within the step (the motor lag), so they are given at the
    three RK4 stage times t, t + h/2 and t + h; the caller evaluates them exactly.
    Written out in scalars (the derivative does not depend on the position, so the stages
    carry only v, q, omega): this is the simulator's hot loop, ~3x faster than the generic
    vector form, and equal to it to rounding (test_dynamics checks this).
    """
    px, py, pz, vx, vy, vz, qw, qx, qy, qz, p, q, r = x
    h2 = 0.5 * h
    ax1, ay1, az1, dw1, dx1, dy1, dz1, dp1, dq1, dr1 = _rates(
        params, vx, vy, vz, qw, qx, qy, qz, p, q, r, w_start)
    vx2, vy2, vz2 = vx + h2 * ax1, vy + h2 * ay1, vz + h2 * az1
    ax2, ay2, az2, dw2, dx2, dy2, dz2, dp2, dq2, dr2 = _rates(
        params, vx2, vy2, vz2, qw + h2 * dw1, qx + h2 * dx1, qy + h2 * dy1, qz + h2 * dz1,
        p + h2 * dp1, q + h2 * dq1, r + h2 * dr1, w_mid)
    vx3, vy3, vz3 = vx + h2 * ax2, vy + h2 * ay2, vz + h2 * az2
    ax3, ay3, az3, dw3, dx3, dy3, dz3, dp3, dq3, dr3 = _rates(
        params, vx3, vy3, vz3, qw + h2 * dw2, qx + h2 * dx2, qy + h2 * dy2, qz + h2 * dz2,
        p + h2 * dp2, q + h2 * dq2, r + h2 * dr2, w_mid)
    vx4, vy4, vz4 = vx + h * ax3, vy + h * ay3, vz + h * az3
    ax4, ay4, az4, dw4, dx4, dy4, dz4, dp4, dq4, dr4 = _rates(
        params, vx4, vy4, vz4, qw + h * dw3, qx + h * dx3, qy + h * dy3, qz + h * dz3,
        p + h * dp3, q + h * dq3, r + h * dr3, w_end)
    h6 = h / 6.0
    qw += h6 * (dw1 + 2.0 * (dw2 + dw3) + dw4)
    qx += h6 * (dx1 + 2.0 * (dx2 + dx3) + dx4)
    qy += h6 * (dy1 + 2.0 * (dy2 + dy3) + dy4)
    qz += h6 * (dz1 + 2.0 * (dz2 + dz3) + dz4)
    inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return (
        px + h6 * (vx + 2.0 * (vx2 + vx3) + vx4),
        py + h6 * (vy + 2.0 * (vy2 + vy3) + vy4),
        pz + h6 * (vz + 2.0 * (vz2 + vz3) + vz4),
        vx + h6 * (ax1 + 2.0 * (ax2 + ax3) + ax4),
        vy + h6 * (ay1 + 2.0 * (ay2 + ay3) + ay4),
        vz + h6 * (az1 + 2.0 * (az2 + az3) + az4),
        qw * inv, qx * inv, qy * inv, qz * inv,
        p + h6 * (dp1 + 2.0 * (dp2 + dp3) + dp4),
        q + h6 * (dq1 + 2.0 * (dq2 + dq3) + dq4),
        r + h6 * (dr1 + 2.0 * (dr2 + dr3) + dr4),
    )

def air_thrusts(params: DynamicsParams, air: Sequence[float], vx: float, vy: float,
                vz: float, qw: float, qx: float, qy: float, qz: float, p: float, q: float,
                speeds: Sequence[float], effectiveness: Sequence[float]
                ) -> tuple[float, float, float, float]:
    """Rotor thrusts T_1..4 [N] with the first-order inflow correction (module docstring).

    Args:
        params: from :func:`params_from_airframe`.
        air: (wx, wy, wz [m/s, map], gx, gy [1/s, map]: gradient of the vertical wind,
            k_v [N/((rad/s)(m/s))]) (core/wind.py).
        vx: vehicle velocity, map x [m/s].
        vy: map y [m/s].
        vz: map z [m/s].
        qw: attitude quaternion body FLU -> map, w [-].
        qx: quaternion x.
        qy: quaternion y.
        qz: quaternion z.
        p: roll rate [rad/s, FLU].
        q: pitch rate [rad/s, FLU].
        speeds: Omega_1..4 [rad/s].
        effectiveness: 1 - f_i per rotor [-].

    a_i = R e3 . (v - w) + (omega x r_i)_z - (R e3)_z (g . r_i^map): rotor 1 at +x (l, 0, 0)
    body, (omega x r_1)_z = -q l; rotor 2 at +y, +p l; rotors 3, 4 the opposite. Positive a_i
    (the rotor climbing through the air) lowers the thrust.

    """
    wx, wy, wz, gx, gy, kv = air
    b = params.thrust_coefficient
    arm = params.arm_length
    bzx = 2.0 * (qx * qz + qw * qy)
    bzy = 2.0 * (qy * qz - qw * qx)
    bzz = 1.0 - 2.0 * (qx * qx + qy * qy)
    axial = bzx * (vx - wx) + bzy * (vy - wy) + bzz * (vz - wz)
    # Map horizontal offsets of rotors 1 (body +x) and 2 (body +y), per unit arm.
    g1 = gx * (1.0 - 2.0 * (qy * qy + qz * qz)) + gy * 2.0 * (qx * qy + qw * qz)
    g2 = gx * 2.0 * (qx * qy - qw * qz) + gy * (1.0 - 2.0 * (qx * qx + qz * qz))
    s1 = arm * (-q - bzz * g1)
    s2 = arm * (p - bzz * g2)
    w1, w2, w3, w4 = speeds
    e1, e2, e3, e4 = effectiveness
    return (e1 * max(0.0, b * w1 * w1 - kv * w1 * (axial + s1)),
            e2 * max(0.0, b * w2 * w2 - kv * w2 * (axial + s2)),
            e3 * max(0.0, b * w3 * w3 - kv * w3 * (axial - s1)),
            e4 * max(0.0, b * w4 * w4 - kv * w4 * (axial - s2)))


def _rates_air(params: DynamicsParams, air: Sequence[float], vx: float, vy: float, vz: float,
               qw: float, qx: float, qy: float, qz: float, p: float, q: float, r: float,
               speeds: Sequence[float], effectiveness: Sequence[float]) -> tuple[float, ...]:
    """:func:`_rates` in wind: drag on the air velocity, thrusts from :func:`air_thrusts`."""
    (inv_m, g, kxm, kym, kzm, cx, cy, cz, iix, iiy, iiz, jx, jy, dx, dy, dz,
     _b, arm, k) = params
    t1, t2, t3, t4 = air_thrusts(params, air, vx, vy, vz, qw, qx, qy, qz, p, q, speeds,
                                 effectiveness)
    w1, w2, w3, w4 = speeds
    omega = w1 - w2 + w3 - w4
    a = (t1 + t2 + t3 + t4) * inv_m
    u_phi = arm * (t2 - t4)
    u_theta = arm * (t3 - t1)
    u_psi = k * (t1 + t3 - t2 - t4)
    return (
        a * 2.0 * (qx * qz + qw * qy) - kxm * (vx - air[0]),
        a * 2.0 * (qy * qz - qw * qx) - kym * (vy - air[1]),
        a * (1.0 - 2.0 * (qx * qx + qy * qy)) - g - kzm * (vz - air[2]),
        -0.5 * (qx * p + qy * q + qz * r),
        0.5 * (qw * p + qy * r - qz * q),
        0.5 * (qw * q + qz * p - qx * r),
        0.5 * (qw * r + qx * q - qy * p),
        cx * q * r + u_phi * iix + jx * q * omega - dx * p * abs(p),
        cy * p * r + u_theta * iiy - jy * p * omega - dy * q * abs(q),
        cz * p * q + u_psi * iiz - dz * r * abs(r),
    )


def rk4_step_air(params: DynamicsParams, air: Sequence[float], x: Sequence[float], h: float,
                 s_start: Sequence[float], s_mid: Sequence[float], s_end: Sequence[float],
                 effectiveness: Sequence[float]) -> State:
    """:func:`rk4_step` in wind, the wind held over h.

    The rotor *speeds* at the three stage times [rad/s] are given, not the inputs: the
    thrusts depend on the state through the inflow.
    """
    px, py, pz, vx, vy, vz, qw, qx, qy, qz, p, q, r = x
    e = effectiveness
    h2 = 0.5 * h
    ax1, ay1, az1, dw1, dx1, dy1, dz1, dp1, dq1, dr1 = _rates_air(
        params, air, vx, vy, vz, qw, qx, qy, qz, p, q, r, s_start, e)
    vx2, vy2, vz2 = vx + h2 * ax1, vy + h2 * ay1, vz + h2 * az1
    ax2, ay2, az2, dw2, dx2, dy2, dz2, dp2, dq2, dr2 = _rates_air(
        params, air, vx2, vy2, vz2, qw + h2 * dw1, qx + h2 * dx1, qy + h2 * dy1,
        qz + h2 * dz1, p + h2 * dp1, q + h2 * dq1, r + h2 * dr1, s_mid, e)
    vx3, vy3, vz3 = vx + h2 * ax2, vy + h2 * ay2, vz + h2 * az2
    ax3, ay3, az3, dw3, dx3, dy3, dz3, dp3, dq3, dr3 = _rates_air(
        params, air, vx3, vy3, vz3, qw + h2 * dw2, qx + h2 * dx2, qy + h2 * dy2,
        qz + h2 * dz2, p + h2 * dp2, q + h2 * dq2, r + h2 * dr2, s_mid, e)
    vx4, vy4, vz4 = vx + h * ax3, vy + h * ay3, vz + h * az3
    ax4, ay4, az4, dw4, dx4, dy4, dz4, dp4, dq4, dr4 = _rates_air(
        params, air, vx4, vy4, vz4, qw + h * dw3, qx + h * dx3, qy + h * dy3, qz + h * dz3,
        p + h * dp3, q + h * dq3, r + h * dr3, s_end, e)
    h6 = h / 6.0
    qw += h6 * (dw1 + 2.0 * (dw2 + dw3) + dw4)
    qx += h6 * (dx1 + 2.0 * (dx2 + dx3) + dx4)
    qy += h6 * (dy1 + 2.0 * (dy2 + dy3) + dy4)
    qz += h6 * (dz1 + 2.0 * (dz2 + dz3) + dz4)
    inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return (
        px + h6 * (vx + 2.0 * (vx2 + vx3) + vx4),
        py + h6 * (vy + 2.0 * (vy2 + vy3) + vy4),
        pz + h6 * (vz + 2.0 * (vz2 + vz3) + vz4),
        vx + h6 * (ax1 + 2.0 * (ax2 + ax3) + ax4),
        vy + h6 * (ay1 + 2.0 * (ay2 + ay3) + ay4),
        vz + h6 * (az1 + 2.0 * (az2 + az3) + az4),
        qw * inv, qx * inv, qy * inv, qz * inv,
        p + h6 * (dp1 + 2.0 * (dp2 + dp3) + dp4),
        q + h6 * (dq1 + 2.0 * (dq2 + dq3) + dq4),
        r + h6 * (dr1 + 2.0 * (dr2 + dr3) + dr4),
    )


def integrate_period_air(params, air, x, h, decay, targets, gaps, effectiveness, substeps,
                         ground):
    """:func:`integrate_period` in wind (``air`` as in :func:`air_thrusts`, held)."""
    c1, c2, c3, c4 = targets
    g1, g2, g3, g4 = gaps
    f = decay[0]
    s_end = (c1 + g1 * f, c2 + g2 * f, c3 + g3 * f, c4 + g4 * f)
    for j in range(substeps):
        f = decay[2 * j + 1]
        s_mid = (c1 + g1 * f, c2 + g2 * f, c3 + g3 * f, c4 + g4 * f)
        f = decay[2 * j + 2]
        s_next = (c1 + g1 * f, c2 + g2 * f, c3 + g3 * f, c4 + g4 * f)
        x = rk4_step_air(params, air, x, h, s_end, s_mid, s_next, effectiveness)
        s_end = s_next
        if x[2] <= ground:
            return x, False
    return x, True


def integrate_period(params, x, h, decay, targets, gaps, effectiveness, substeps, ground):
    """``substeps`` RK4 steps of h [s] with the exact lag speeds at the stage times.

    The simulator's inner loop for a period without a fault event, as one call: the
    rotor speeds at stage m are c + g decay[m] (decay from motors.stage_decay_factors),
    ``targets`` c and ``gaps`` g per rotor, the inputs at the end of a substep reused as
    the start of the next. Returns (x, True) after the last substep, or (x, False) as
    soon as a substep ends at or below ``ground`` [m] (the caller then handles the
    contact from the start of the period).
    """
    c1, c2, c3, c4 = targets
    g1, g2, g3, g4 = gaps
    f = decay[0]
    w_end = rotor_inputs(params, (c1 + g1 * f, c2 + g2 * f, c3 + g3 * f, c4 + g4 * f),
                         effectiveness)
    for j in range(substeps):
        f = decay[2 * j + 1]
        w_mid = rotor_inputs(params, (c1 + g1 * f, c2 + g2 * f, c3 + g3 * f,
                                      c4 + g4 * f), effectiveness)
        f = decay[2 * j + 2]
        w_next = rotor_inputs(params, (c1 + g1 * f, c2 + g2 * f, c3 + g3 * f,
                                       c4 + g4 * f), effectiveness)
        x = rk4_step(params, x, h, w_end, w_mid, w_next)
        w_end = w_next
        if x[2] <= ground:
            return x, False
    return x, True


#: Functions of the step that period_integrator compiles (each calls the others by name).
_KERNEL_NAMES = ('rotor_inputs', '_rates', 'rk4_step', 'integrate_period', 'air_thrusts',
                 '_rates_air', 'rk4_step_air', 'integrate_period_air')
_compiled_period = None
_compiled_period_air = None


def period_integrator_air():
    """integrate_period_air compiled like :func:`period_integrator` (or the Python one)."""
    period_integrator()
    return _compiled_period_air


def period_integrator():
    """integrate_period compiled with numba (core/compiled.py), or the Python one.

    The compiled functions are copies of this module's (same code objects) whose global
    names resolve to each other's compiled versions, so one source serves both: the
    plain-Python functions stay what every other caller uses. numba's arithmetic is plain
    IEEE float math (no fast-math), so both give the same numbers to the bit
    (test/core/test_compiled.py); the machine code is cached next to this file.
    """
    global _compiled_period, _compiled_period_air
    if _compiled_period is None:
        from quadftc_ros.core import compiled

        jit = compiled.jit()
        if jit is None:
            _compiled_period = integrate_period
            _compiled_period_air = integrate_period_air
        else:
            namespace = dict(globals())
            for name in _KERNEL_NAMES:
                function = globals()[name]
                clone = types.FunctionType(function.__code__, namespace, function.__name__,
                                           function.__defaults__)
                clone.__qualname__, clone.__doc__ = function.__qualname__, function.__doc__
                clone.__module__ = function.__module__
                namespace[name] = jit(clone)
            _compiled_period = namespace['integrate_period']
            _compiled_period_air = namespace['integrate_period_air']
    return _compiled_period


def derivative(params: DynamicsParams, x: Sequence[float], w: Sequence[float]) -> State:
    """x_dot = f(x, w): Eqs 1-4 with the attitude as a quaternion.

    Args:
        params: from :func:`params_from_airframe`.
        x: the 13-float state (module docstring).
        w: (u_z [N], u_phi, u_theta, u_psi [N m], Omega [rad/s]) from :func:`rotor_inputs`.

    Returns:
        The 13-float state derivative. Translational (Eq 1, map ENU):
        v_dot = (u_z/m) R e3 - g e3 - (k/m) v; R e3 is the body z axis in the map (the
        (sin psi sin phi + cos psi sin theta cos phi, ...) column of Eq 1). Rotational (Eq 2,
        body): p_dot = (Iyy-Izz)/Ixx q r + u_phi/Ixx + J_T/Ixx q Omega - k_phi/Ixx p|p|, etc.
        Kinematics: q_dot = 1/2 q (x) [0, omega].

    """
    return (x[3], x[4], x[5], *_rates(params, *x[3:13], w))


def derivative_air(params: DynamicsParams, air: Sequence[float], x: Sequence[float],
                   speeds: Sequence[float], effectiveness: Sequence[float]) -> State:
    """x_dot in wind (``air`` as in :func:`air_thrusts`, rotor speeds [rad/s])."""
    return (x[3], x[4], x[5], *_rates_air(params, air, *x[3:13], speeds, effectiveness))


def normalize_state(x: Sequence[float]) -> State:
    """Renormalise the quaternion part of a state (integration drifts its norm)."""
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return (x[0], x[1], x[2], x[3], x[4], x[5], qw * inv, qx * inv, qy * inv, qz * inv,
            x[10], x[11], x[12])


