"""Closed-loop regression check: save the logs of five flights, or compare two saved sets.

The flights (``FLIGHTS``) are 20 s runs of bench/control_scenarios.py ``run()`` (EKF + FDI,
noise on): the nominal flight, 30 % on motor 1 at t = 10 s, 70 % on motor 2 with the
supervisor-like descent (three-rotor law, and without it: the NDI loop's spinning-frame
branch), and the PID rate loop at 30 %. Besides the ClosedLoop log (which has the
effectiveness the FDI gave), every EstimatedState with its covariances and the EKF's final
state, covariances and counters are recorded, so that a change in a value no downstream
stage uses still shows.

    python tools/closed_loop_logs.py save DIR        # with the tree under test first on sys.path
    python tools/closed_loop_logs.py compare DIR_A DIR_B
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

FLIGHTS = {'nominal': {}, 'm1_30pct': {'motor': 1, 'loss': 0.3},
           # Three-rotor flight (spin, yaw given up) and, without the three-rotor law, the
           # NDI loop's spinning-frame branch.
           'm2_70pct_descent': {'motor': 2, 'loss': 0.7, 'descent': True},
           'm2_70pct_cascade': {'motor': 2, 'loss': 0.7, 'descent': True,
                                'rate_settings': {'complete_loss_law': False}},
           'pid_m1_30pct': {'motor': 1, 'loss': 0.3, 'rate_controller': 'pid'}}


def _record(flight: dict) -> dict[str, np.ndarray]:
    sys.path.insert(0, str(Path.cwd() / 'bench'))
    import control_scenarios as bench

    from quadftc_ros.core.closed_loop import ClosedLoop

    rows: dict[str, list] = {}
    original = ClosedLoop._estimate

    def estimate(self):
        est = original(self)
        for name in ('position', 'velocity', 'euler', 'euler_rates', 'body_rates',
                     'pose_covariance', 'twist_covariance'):
            rows.setdefault('est_' + name, []).append(np.array(getattr(est, name)))
        rows.setdefault('est_valid', []).append(est.valid)
        return est

    ClosedLoop._estimate = estimate
    flight = dict(flight)
    if flight.pop('descent', False):
        flight['setpoint_fn'] = bench.descent_after_fault()
    try:
        log, loop = bench.run(duration=20.0, return_loop=True, **flight)
    finally:
        ClosedLoop._estimate = original
    out = {f'log_{k}': np.asarray(v) for k, v in vars(log).items() if k != 'mode'}
    out.update({k: np.asarray(v) for k, v in rows.items()})
    out['ekf_attitude_state'] = loop.estimator.attitude_state
    out['ekf_attitude_covariance'] = loop.estimator.attitude_covariance
    out['ekf_horizontal_covariance'] = loop.estimator.horizontal_covariance
    out['ekf_onset_events'] = np.array(loop.estimator.onset_events)
    out['ekf_divergence_resets'] = np.array(loop.estimator.divergence_resets)
    out['log_mode'] = np.array(log.mode)
    return out


def save(directory: Path) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    for name, flight in FLIGHTS.items():
        np.savez(directory / f'{name}.npz', **_record(flight))
        print(f'saved {directory / name}.npz')


def compare(a: Path, b: Path) -> int:
    worst_all = 0.0
    for name in FLIGHTS:
        da, db = np.load(a / f'{name}.npz'), np.load(b / f'{name}.npz')
        identical = True
        for key in sorted(set(da.files) | set(db.files)):
            if key not in da.files or key not in db.files:
                print(f'{name}: {key} missing on one side')
                identical = False
                continue
            x, y = da[key], db[key]
            if x.shape != y.shape:
                print(f'{name}: {key} shapes differ {x.shape} vs {y.shape}')
                identical = False
                continue
            if np.array_equal(x, y, equal_nan=x.dtype.kind == 'f'):
                continue
            identical = False
            diff = np.abs(x.astype(float) - y.astype(float))
            scale = np.maximum(np.abs(x.astype(float)), 1e-300)
            first = int(np.argmax(np.any(diff.reshape(diff.shape[0], -1) > 0, axis=1))) \
                if diff.ndim else 0
            worst = float(np.nanmax(diff))
            worst_all = max(worst_all, worst)
            print(f'{name}: {key} max abs diff {worst:.3e} (max rel '
                  f'{float(np.nanmax(diff / scale)):.3e}), first differing row {first}')
        print(f'{name}: {"bit-identical" if identical else "DIFFERENT"}')
    print(f'max abs difference over everything: {worst_all:.3e}')
    return 0


if __name__ == '__main__':
    if sys.argv[1] == 'save':
        save(Path(sys.argv[2]))
    else:
        sys.exit(compare(Path(sys.argv[2]), Path(sys.argv[3])))
