"""Lower bound on the peak tilt after a complete rotor loss: open-loop optimal control.

What any controller could do at best on this airframe: the truth model (config/airframe.yaml,
with rotor gyro, rotational drag and the first-order motor lag), hovering, loses rotor 2 at
t = 0; the controller knows it after ``--delay`` (the graph: 20 ms, one FDI sample plus the
pipeline) and until then the rotors keep their hover commands. The speed commands of rotors
1, 3 and 4 are then optimised over ``--horizon`` seconds (piecewise constant: 25 ms steps for
the first 0.3 s, 50 ms after) to minimise a smooth maximum of the tilt of body z from the
vertical, with a penalty that keeps the sink below 1 m/s and 1 m (so that the answer is not
a fall). Perfect knowledge, no noise, no estimator: a bound, not a controller.
docs/control.md ("Complete loss") compares it with the three-rotor law.

    .venv/bin/python bench/three_rotor_bound.py [--horizon 1.5] [--starts 2]

Last line: JSON with ``peak_tilt_deg`` (best over the starts), ``final_tilt_deg``,
``final_spin_radps``, ``sink_m``, ``horizon_s``, ``delay_s``, ``wall_s``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadftc_ros.core.airframe import load_airframe  # noqa: E402

TRUTH = load_airframe(section='truth')
DT = 0.0025            #: integration step [s] (explicit Euler, fine at this step for 1.5 s)
SHARPNESS = 40.0       #: log-sum-exp sharpness of the smooth maximum [1/rad]
LOST = 1               #: rotor 2 (index 1)


def _intervals(delay: float, horizon: float) -> np.ndarray:
    """Edges of the piecewise-constant command intervals [s]."""
    edges = list(np.arange(delay, 0.3, 0.025)) + list(np.arange(0.3, horizon, 0.05))
    return np.array([*edges, horizon])


def simulate(commands: np.ndarray, edges: np.ndarray, horizon: float) -> tuple:
    """Batch of runs: commands (B, intervals, 3) in [0, 1] x Omega_max for rotors 1, 3, 4.

    Returns the tilt history (B, steps) [rad] and the final state (dict of (B,) arrays).
    """
    af = TRUTH
    ixx, iyy, izz = af.inertia
    kr = np.asarray(af.rotational_drag, dtype=float)
    b, length, k = af.thrust_coefficient, af.arm_length, af.torque_to_thrust_ratio
    hover = af.hover_speed
    batch = commands.shape[0]
    steps = int(round(horizon / DT))
    which = np.searchsorted(edges, np.arange(steps) * DT, side='right') - 1
    speeds = np.full((batch, 4), hover)
    qw, qx, qy, qz = np.ones(batch), np.zeros(batch), np.zeros(batch), np.zeros(batch)
    p, q, r = np.zeros(batch), np.zeros(batch), np.zeros(batch)
    vz, z = np.zeros(batch), np.zeros(batch)
    tilt = np.zeros((batch, steps))
    decay = math.exp(-af.motor_bandwidth * DT)
    for n in range(steps):
        if which[n] >= 0:
            c = commands[:, which[n], :] * af.motor_speed_max
            target = np.stack([c[:, 0], np.zeros(batch), c[:, 1], c[:, 2]], axis=1)
        else:
            target = np.full((batch, 4), hover)
        speeds = target + (speeds - target) * decay
        thrust = b * speeds**2
        thrust[:, LOST] = 0.0
        u_z = thrust.sum(axis=1)
        tau_x = length * (thrust[:, 1] - thrust[:, 3])
        tau_y = length * (thrust[:, 2] - thrust[:, 0])
        tau_z = k * (thrust[:, 0] + thrust[:, 2] - thrust[:, 1] - thrust[:, 3])
        omega = speeds[:, 0] - speeds[:, 1] + speeds[:, 2] - speeds[:, 3]
        dp = ((iyy - izz) * q * r + tau_x + af.rotor_inertia * q * omega
              - kr[0] * p * np.abs(p)) / ixx
        dq = ((izz - ixx) * p * r + tau_y - af.rotor_inertia * p * omega
              - kr[1] * q * np.abs(q)) / iyy
        dr = ((ixx - iyy) * p * q + tau_z - kr[2] * r * np.abs(r)) / izz
        dqw = -0.5 * (qx * p + qy * q + qz * r)
        dqx = 0.5 * (qw * p + qy * r - qz * q)
        dqy = 0.5 * (qw * q + qz * p - qx * r)
        dqz = 0.5 * (qw * r + qx * q - qy * p)
        vz = vz + DT * (u_z / af.mass * (1.0 - 2.0 * (qx * qx + qy * qy)) - af.gravity)
        z = z + DT * vz
        p, q, r = p + DT * dp, q + DT * dq, r + DT * dr
        qw, qx, qy, qz = qw + DT * dqw, qx + DT * dqx, qy + DT * dqy, qz + DT * dqz
        norm = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw / norm, qx / norm, qy / norm, qz / norm
        tilt[:, n] = np.arccos(np.clip(1.0 - 2.0 * (qx * qx + qy * qy), -1.0, 1.0))
    return tilt, {'r': r, 'vz': vz, 'z': z}


def cost(commands: np.ndarray, edges: np.ndarray, horizon: float) -> np.ndarray:
    """Smooth peak tilt [rad] + sink penalty, per run of the batch."""
    tilt, final = simulate(commands, edges, horizon)
    peak = np.log(np.exp(SHARPNESS * tilt).mean(axis=1)) / SHARPNESS
    sink = 2.0 * np.maximum(-final['vz'] - 1.0, 0.0)**2 + 0.5 * np.maximum(-final['z'] - 1.0,
                                                                           0.0)**2
    return peak + sink


def main(argv=None) -> int:
    """Optimise from a few starts and print the best bound as JSON last."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--horizon', type=float, default=1.5, help='[s]')
    parser.add_argument('--delay', type=float, default=0.02, help='detection delay [s]')
    parser.add_argument('--starts', type=int, default=2, help='optimisation starts')
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    wall = time.monotonic()
    edges = _intervals(args.delay, args.horizon)
    shape = (len(edges) - 1, 3)
    size = shape[0] * shape[1]
    start = np.tile([1.35 * TRUTH.hover_speed / TRUTH.motor_speed_max] * 2 + [0.0],
                    (shape[0], 1)).ravel()
    rng = np.random.default_rng(args.seed)

    def value_and_gradient(x: np.ndarray):
        # Forward differences, all perturbations in one batch.
        step = 1e-4
        batch = np.repeat(x[None, :], size + 1, axis=0)
        batch[1:] += step * np.eye(size)
        values = cost(batch.reshape(-1, *shape), edges, args.horizon)
        return values[0], (values[1:] - values[0]) / step

    best = None
    for trial in range(args.starts):
        x0 = start if trial == 0 else np.clip(start + 0.2 * rng.standard_normal(size), 0, 1)
        result = minimize(value_and_gradient, x0, jac=True, method='L-BFGS-B',
                          bounds=[(0.0, 1.0)] * size, options={'maxiter': 400})
        tilt, final = simulate(result.x.reshape(1, *shape), edges, args.horizon)
        run = {'peak_tilt_deg': math.degrees(float(tilt.max())),
               'final_tilt_deg': math.degrees(float(tilt[0, -1])),
               'final_spin_radps': float(final['r'][0]), 'sink_m': float(-final['z'][0])}
        print(f'start {trial}:', ' '.join(f'{k}={v:.2f}' for k, v in run.items()), flush=True)
        if best is None or run['peak_tilt_deg'] < best['peak_tilt_deg']:
            best = run
    print(json.dumps({**best, 'horizon_s': args.horizon, 'delay_s': args.delay,
                      'wall_s': round(time.monotonic() - wall, 1)}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
