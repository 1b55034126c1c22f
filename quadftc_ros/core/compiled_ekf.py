"""The EKF step compiled with numba (issue 16): ``step_kernel`` and ``compiled_step``.

One filter step of core/ekf.Estimator with complete measurements (every sensor component
finite), which is every step of a normal flight, as a single function that numba compiles
(core/compiled.py decides whether). It does what ``Estimator.update``'s general path does,
with the same operations in the same order: the prediction in the same scalar expressions,
the matrix products as the same BLAS calls (numba passes np.dot and @ on float64 arrays to
BLAS gemm/gemv/ddot, as numpy does; numba's BLAS is scipy's OpenBLAS, numpy's is its own,
and with the pinned wheels on this machine the two agree to the bit), and the two inverses
as the LAPACK routines scipy and numpy use (``_attitude_inverse`` and
``_horizontal_inverse``). So the results are equal to the bit
(test/core/test_ekf_compiled.py, which would catch a pin or a CPU that breaks this).
Anything unusual (a NaN component, an unhealthy result, an S whose inverse scipy would
take by another route, a linear-algebra error) makes the kernel decline without side
effects, and the general path, unchanged, handles that step.

It lives apart from core/ekf.py because numba's disk cache is keyed to the source file: an
edit of the estimator's Python does not recompile this (about 20 s of CPU, a minute or
more of wall time on a loaded machine).
"""

from __future__ import annotations

import math
import types

import numpy as np
from scipy.linalg import inv as scipy_inv

__all__ = ['DONE', 'DECLINED', 'compiled_step', 'step_kernel']


#: Kernel status: the step was done / declined (the caller runs the general path).
DONE, DECLINED = 0, 1


def _attitude_inverse(S: np.ndarray) -> tuple[np.ndarray, bool]:
    """(S^-1, True) as the attitude update takes it: scipy.linalg.inv (what filterpy calls).

    The compiled form (``_attitude_inverse_compiled``) returns (S, False) where it could
    not give scipy's result to the bit.
    """
    return scipy_inv(S), True


def _horizontal_inverse(S: np.ndarray) -> tuple[np.ndarray, bool]:
    """(S^-1, True) as the horizontal update takes it: numpy.linalg.inv (LAPACK gesv on I)."""
    return np.linalg.inv(S), True


def _attitude_inverse_compiled(S: np.ndarray) -> tuple[np.ndarray, bool]:
    """scipy.linalg.inv's result for S, or (S, False) where it takes another route.

    scipy (1.17) inspects S first: a diagonal or triangular S is inverted as such, an
    exactly symmetric one by Cholesky (potrf/potri); only a general S goes through getrf,
    gecon (which changes nothing) and getri, which is what numba's np.linalg.inv calls in
    the same LAPACK. The attitude update's S = H P H^T + R is never exactly symmetric in
    practice (the BLAS products round differently), so declining the rest costs nothing.
    Non-finite S is declined too (scipy raises ValueError for it, the general path too).
    """
    n = S.shape[0]
    lower = upper = False
    symmetric = True
    for i in range(n):
        if not math.isfinite(S[i, i]):
            return S, False
        for j in range(i + 1, n):
            above, below = S[i, j], S[j, i]
            if not (math.isfinite(above) and math.isfinite(below)):
                return S, False
            if above != 0.0:
                upper = True
            if below != 0.0:
                lower = True
            if above != below:
                symmetric = False
    if symmetric or not (lower and upper):
        return S, False
    # C order, as scipy returns it (numba's inv gives Fortran order).
    return np.ascontiguousarray(np.linalg.inv(S)), True


def _horizontal_inverse_compiled(S: np.ndarray) -> tuple[np.ndarray, bool]:
    """numpy.linalg.inv's result for S (gesv with B = I, as numpy calls it), or declined."""
    n = S.shape[0]
    for i in range(n):
        for j in range(n):
            if not math.isfinite(S[i, j]):
                return S, False
    return np.ascontiguousarray(np.linalg.solve(S, np.eye(n))), True


def _joseph_finish(x, P, y, H, R, identity, PHT, S_inv):
    """The rest of ``ekf_update`` once PHT = P H^T and S^-1 are known: (x+, P+)."""
    K = np.dot(PHT, S_inv)
    x = x + np.dot(K, y)
    I_KH = identity - np.dot(K, H)
    P = np.dot(np.dot(I_KH, P), I_KH.T) + np.dot(np.dot(K, R), K.T)
    return x, P


def _wrap(angle: float) -> float:
    """frames.wrap_angle (here so that the kernel compiles without frames.py)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _norm(values: np.ndarray) -> float:
    """frames.vector_norm: sqrt(v . v) through BLAS ddot, like numpy.linalg.norm."""
    return math.sqrt(np.dot(values, values))


def step_kernel(att_x, att_P, hor_x, hor_P, F, Q, Fh, Qh, dt, before, after, lag, allocation,
                 model, attitude, gyro, position, velocity, att_R, att_I, hor_H, hor_R, hor_I,
                 gate):
    """One predict + correct of both filters with complete measurements (see above).

    The inputs are not changed.

    Args:
        att_x: attitude/altitude state (12, 1), order ATTITUDE_STATE_NAMES.
        att_P: its covariance (12, 12).
        hor_x: horizontal state (6, 1), order HORIZONTAL_STATE_NAMES.
        hor_P: its covariance (6, 6).
        F: attitude transition for dt (12, 12).
        Q: attitude process noise for dt (12, 12).
        Fh: horizontal transition for dt (6, 6).
        Qh: horizontal process noise for dt (6, 6).
        dt: time since the last sample [s] (> 0).
        before: rotor thrusts [N] at the last sample (4,).
        after: rotor thrusts [N] at this sample (4,).
        lag: (settle, m1, m2) of ``Estimator._mean_thrusts`` for dt.
        allocation: B (4 x 4), thrusts -> [u_z, u_phi, u_theta, u_psi].
        model: [b, ixx, iyy, izz, mass, gravity, drag_x, drag_y, pitch_limit] (SI units).
        attitude: AHRS quaternion [w, x, y, z] (4,), body -> map.
        gyro: body rates [rad/s, FLU] (3,).
        position: GNSS x, y and altimeter z [m, map] (3,).
        velocity: GNSS velocity [m/s, map] (3,).
        att_R: attitude measurement covariance (8, 8).
        att_I: the 12 x 12 identity.
        hor_H: horizontal measurement matrix (4, 6).
        hor_R: horizontal measurement covariance (4, 4).
        hor_I: the 6 x 6 identity.
        gate: [gyro_std^2, onset_gate_sigma^2, onset_accel_std^2].

    Returns:
        (status, att_x, att_P, hor_x, hor_P, onset events, out) with out =
        [x, y, z, vx, vy, vz, phi, theta, psi, phi_dot, theta_dot, psi_dot, p, q, r] of the
        corrected state; status DECLINED returns the inputs and an empty out.

    """
    declined = (DECLINED, att_x, att_P, hor_x, hor_P, 0, np.empty(0))
    b, ixx, iyy, izz = model[0], model[1], model[2], model[3]
    m, g, pitch_limit = model[4], model[5], model[8]
    # --- the measurements, complete or declined (Estimator._attitude_measurement) ---------
    qw, qx, qy, qz = attitude[0], attitude[1], attitude[2], attitude[3]
    gyro_p, gyro_q, gyro_r = gyro[0], gyro[1], gyro[2]
    pos_x, pos_y, pos_z = position[0], position[1], position[2]
    vel_x, vel_y, vel_z = velocity[0], velocity[1], velocity[2]
    for value in (qw, qx, qy, qz, gyro_p, gyro_q, gyro_r, pos_x, pos_y, pos_z, vel_x, vel_y,
                  vel_z):
        if not math.isfinite(value):
            return declined
    q_norm = _norm(np.array([qw, qx, qy, qz]))
    if not q_norm > 1e-6:
        return declined
    w, x_, y_, z_ = qw / q_norm, qx / q_norm, qy / q_norm, qz / q_norm
    meas_roll = math.atan2(2.0 * (w * x_ + y_ * z_), 1.0 - 2.0 * (x_ * x_ + y_ * y_))
    sin_pitch = 2.0 * (w * y_ - z_ * x_)
    sin_pitch = sin_pitch if sin_pitch < 1.0 else 1.0      # min(1.0, v) as Python takes it
    sin_pitch = sin_pitch if sin_pitch > -1.0 else -1.0    # max(-1.0, v)
    meas_pitch = math.asin(sin_pitch)
    meas_yaw = math.atan2(2.0 * (w * z_ + x_ * y_), 1.0 - 2.0 * (y_ * y_ + z_ * z_))
    # --- mean thrusts over the step and the wrench (Estimator._mean_thrusts) --------------
    settle, m1, m2 = lag[0], lag[1], lag[2]
    mean = np.empty(4)
    for i in range(4):
        speed_a = math.sqrt(max(before[i], 0.0) / b)
        speed_b = math.sqrt(max(after[i], 0.0) / b)
        gap = (speed_a - speed_b) / settle
        target = speed_a - gap
        mean[i] = b * (target * target + 2.0 * target * gap * m1 + gap * gap * m2)
    wrench = allocation @ mean
    u_z, u_phi, u_theta, u_psi = wrench[0], wrench[1], wrench[2], wrench[3]
    # --- attitude prediction (Estimator._predict_attitude, same expressions) --------------
    phi, dphi, theta, dtheta = att_x[0, 0], att_x[1, 0], att_x[2, 0], att_x[3, 0]
    psi, dpsi, z, vz = att_x[4, 0], att_x[5, 0], att_x[6, 0], att_x[7, 0]
    d_p, d_q, d_r, d_z = att_x[8, 0], att_x[9, 0], att_x[10, 0], att_x[11, 0]
    sr, cr = math.sin(phi), math.cos(phi)
    sp, cp = math.sin(theta), math.cos(theta)
    p = dphi - sp * dpsi
    q = cr * dtheta + sr * cp * dpsi
    r = -sr * dtheta + cr * cp * dpsi
    hp, hq, hr = ixx * p, iyy * q, izz * r
    p_next = p + dt * ((u_phi - (q * hr - r * hq)) / ixx + d_p)
    q_next = q + dt * ((u_theta - (r * hp - p * hr)) / iyy + d_q)
    r_next = r + dt * ((u_psi - (p * hq - q * hp)) / izz + d_r)
    half_dt = 0.5 * dt
    tx, ty, tz = half_dt * (p + p_next), half_dt * (q + q_next), half_dt * (r + r_next)
    angle = _norm(np.array([tx, ty, tz]))
    half = 0.5 * angle
    scale = math.sin(half) / angle if angle > 1e-12 else 0.5
    dw, dx, dy, dz = math.cos(half), tx * scale, ty * scale, tz * scale
    # quat_from_euler(phi, theta, psi)
    hcr, hsr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    hcp, hsp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    hcy, hsy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    aw = hcr * hcp * hcy + hsr * hsp * hsy
    ax = hsr * hcp * hcy - hcr * hsp * hsy
    ay = hcr * hsp * hcy + hsr * hcp * hsy
    az = hcr * hcp * hsy - hsr * hsp * hcy
    bw = aw * dw - ax * dx - ay * dy - az * dz
    bx = aw * dx + ax * dw + ay * dz - az * dy
    by = aw * dy - ax * dz + ay * dw + az * dx
    bz = aw * dz + ax * dy - ay * dx + az * dw
    b_norm = _norm(np.array([bw, bx, by, bz]))
    if not (math.isfinite(b_norm) and b_norm >= 1e-12):
        return declined   # the general path raises its ValueError
    bw, bx, by, bz = bw / b_norm, bx / b_norm, by / b_norm, bz / b_norm
    roll = math.atan2(2.0 * (bw * bx + by * bz), 1.0 - 2.0 * (bx * bx + by * by))
    sin_pitch = 2.0 * (bw * by - bz * bx)
    sin_pitch = sin_pitch if sin_pitch < 1.0 else 1.0
    sin_pitch = sin_pitch if sin_pitch > -1.0 else -1.0
    pitch = math.asin(sin_pitch)
    yaw = math.atan2(2.0 * (bw * bz + bx * by), 1.0 - 2.0 * (by * by + bz * bz))
    pitch = pitch if not (-pitch_limit > pitch) else -pitch_limit   # max(pitch, -limit)
    pitch = pitch if not (pitch_limit < pitch) else pitch_limit     # min(..., limit)
    sr2, cr2 = math.sin(roll), math.cos(roll)
    cp2, tp2 = math.cos(pitch), math.tan(pitch)
    a_z = -g + u_z / m * cr * cp + d_z
    x_pred = np.array([
        roll, p_next + (q_next * sr2 + r_next * cr2) * tp2,
        pitch, q_next * cr2 - r_next * sr2,
        yaw, (q_next * sr2 + r_next * cr2) / cp2,
        z + dt * vz + 0.5 * dt * dt * a_z, vz + dt * a_z,
        d_p, d_q, d_r, d_z]).reshape((12, 1))
    P_pred = F @ att_P @ F.T + Q
    # --- horizontal prediction (Estimator._predict_horizontal) at the mid-step attitude ---
    mid_roll, mid_pitch, mid_yaw = 0.5 * (phi + roll), 0.5 * (theta + pitch), 0.5 * (psi + yaw)
    cr, sr = math.cos(mid_roll), math.sin(mid_roll)
    sp = math.sin(mid_pitch)
    cy, sy = math.cos(mid_yaw), math.sin(mid_yaw)
    column = (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr)
    xh = np.empty(6)
    for i in range(6):
        xh[i] = hor_x[i, 0]
    for axis in range(2):
        pos, vel, bias = 3 * axis, 3 * axis + 1, 3 * axis + 2
        accel = u_z / m * column[axis] - model[6 + axis] / m * xh[vel] + xh[bias]
        xh[pos] += dt * xh[vel] + 0.5 * dt * dt * accel
        xh[vel] += dt * accel
    xh_pred = xh.reshape((6, 1))
    Ph_pred = Fh @ hor_P @ Fh.T + Qh
    # --- h(x) and its Jacobian (Estimator._h, _h_jacobian) ---------------------------------
    phi, dphi, theta, dtheta = x_pred[0, 0], x_pred[1, 0], x_pred[2, 0], x_pred[3, 0]
    psi, dpsi, z, vz = x_pred[4, 0], x_pred[5, 0], x_pred[6, 0], x_pred[7, 0]
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    hx = np.array([phi, theta, psi, dphi - sth * dpsi, cphi * dtheta + sphi * cth * dpsi,
                   -sphi * dtheta + cphi * cth * dpsi, z, vz])
    H = np.zeros((8, 12))
    H[0, 0] = H[1, 2] = H[2, 4] = H[6, 6] = H[7, 7] = 1.0
    H[3, 1], H[3, 5], H[3, 2] = 1.0, -sth, -cth * dpsi
    H[4, 3], H[4, 5] = cphi, sphi * cth
    H[4, 0], H[4, 2] = -sphi * dtheta + cphi * cth * dpsi, -sphi * sth * dpsi
    H[5, 3], H[5, 5] = -sphi, cphi * cth
    H[5, 0], H[5, 2] = -cphi * dtheta - sphi * cth * dpsi, -cphi * sth * dpsi
    # --- fault-onset gate (Estimator._onset_inflation) -------------------------------------
    gyro_var, gate_sigma2, onset_var = gate[0], gate[1], gate[2]
    innovation = (gyro_p - hx[3], gyro_q - hx[4], gyro_r - hx[5])
    onsets = 0
    for axis in range(3):
        h = H[3 + axis]
        s = (h @ P_pred) @ h + gyro_var
        if innovation[axis] * innovation[axis] > gate_sigma2 * s:
            gamma = F[:, 8 + axis]
            P_pred += onset_var * np.outer(gamma, gamma)
            onsets += 1
    # --- attitude update (ekf_update with scipy's inverse) ---------------------------------
    y = np.empty((8, 1))
    measured = (meas_roll, meas_pitch, meas_yaw, gyro_p, gyro_q, gyro_r, pos_z, vel_z)
    for i in range(8):
        y[i, 0] = measured[i] - hx[i]
    y[0, 0] = _wrap(y[0, 0])
    y[2, 0] = _wrap(y[2, 0])
    PHT = np.dot(P_pred, H.T)
    S = np.dot(H, PHT) + att_R
    S_inv, ok = _attitude_inverse(S)
    if not ok:
        return declined
    x_new, P_new = _joseph_finish(x_pred, P_pred, y, H, att_R, att_I, PHT, S_inv)
    x_new[0, 0] = _wrap(x_new[0, 0])
    limited = x_new[2, 0]
    limited = limited if not (-pitch_limit > limited) else -pitch_limit   # max(v, -limit)
    limited = limited if not (pitch_limit < limited) else pitch_limit     # min(v, limit)
    x_new[2, 0] = limited
    x_new[4, 0] = _wrap(x_new[4, 0])
    P_new = 0.5 * (P_new + P_new.T)
    # --- horizontal update (ekf_update with numpy's inverse) -------------------------------
    zh = np.empty((4, 1))
    zh[0, 0], zh[1, 0], zh[2, 0], zh[3, 0] = pos_x, pos_y, vel_x, vel_y
    innovation_h = zh - np.dot(hor_H, xh_pred)
    PHT_h = np.dot(Ph_pred, hor_H.T)
    S_h = np.dot(hor_H, PHT_h) + hor_R
    S_h_inv, ok = _horizontal_inverse(S_h)
    if not ok:
        return declined
    xh_new, Ph_new = _joseph_finish(xh_pred, Ph_pred, innovation_h, hor_H, hor_R, hor_I,
                                    PHT_h, S_h_inv)
    # --- health (Estimator._healthy): anything else goes the general way --------------------
    for state, cov in ((x_new, P_new), (xh_new, Ph_new)):
        n = cov.shape[0]
        largest = -math.inf
        for i in range(n):
            if not math.isfinite(state[i, 0]):
                return declined
            for j in range(n):
                if not math.isfinite(cov[i, j]):
                    return declined
            if cov[i, i] > largest:
                largest = cov[i, i]
        if largest > 1.0e6:
            return declined
    # --- output (Estimator._output) --------------------------------------------------------
    phi, dphi, theta, dtheta = x_new[0, 0], x_new[1, 0], x_new[2, 0], x_new[3, 0]
    psi, dpsi = x_new[4, 0], x_new[5, 0]
    sr, cr = math.sin(phi), math.cos(phi)
    sp, cp = math.sin(theta), math.cos(theta)
    out = np.array([xh_new[0, 0], xh_new[3, 0], x_new[6, 0], xh_new[1, 0], xh_new[4, 0],
                    x_new[7, 0], phi, theta, psi, dphi, dtheta, dpsi,
                    dphi - sp * dpsi, cr * dtheta + sr * cp * dpsi,
                    -sr * dtheta + cr * cp * dpsi])
    return DONE, x_new, P_new, xh_new, Ph_new, onsets, out


#: The functions the compiled step is made of, and the compiled stand-ins of the inverses.
_STEP_KERNEL_NAMES = ('_wrap', '_norm', '_joseph_finish', 'step_kernel')
_COMPILED_STANDINS = {'_attitude_inverse': '_attitude_inverse_compiled',
                      '_horizontal_inverse': '_horizontal_inverse_compiled'}
_compiled_step_cache: list = []     # [kernel or None, namespace of the compiled functions]


def compiled_step():
    """``step_kernel`` compiled with numba (core/compiled.py), or None without it.

    As in dynamics.period_integrator, the compiled functions are copies of this module's
    (same code objects) in a namespace where their global names resolve to each other's
    compiled versions, and the two inverses to their compiled stand-ins; the plain-Python
    ``step_kernel`` stays as the reference (test/core/test_ekf_compiled.py). None means
    Estimator.update takes its general path every step (QUADFTC_JIT=0 or no numba).
    Compilation is lazy (first call); the machine code is cached on disk next to this file.
    """
    if not _compiled_step_cache:
        from quadftc_ros.core import compiled

        jit = compiled.jit()
        kernel, namespace = None, {}
        if jit is not None:
            namespace = dict(globals())
            for name, standin in _COMPILED_STANDINS.items():
                namespace[name] = jit(_clone(globals()[standin], namespace))
            for name in _STEP_KERNEL_NAMES:
                namespace[name] = jit(_clone(globals()[name], namespace))
            kernel = namespace['step_kernel']
        _compiled_step_cache.extend((kernel, namespace))
    return _compiled_step_cache[0]


def _compiled_standin(name: str):
    """The compiled stand-in of ``_attitude_inverse`` or ``_horizontal_inverse`` (tests)."""
    compiled_step()
    return _compiled_step_cache[1][name]


def _clone(function, namespace: dict):
    """A copy of ``function`` whose globals are ``namespace`` (same code, name and doc)."""
    clone = types.FunctionType(function.__code__, namespace, function.__name__,
                               function.__defaults__)
    clone.__qualname__, clone.__doc__ = function.__qualname__, function.__doc__
    clone.__module__ = function.__module__
    return clone
