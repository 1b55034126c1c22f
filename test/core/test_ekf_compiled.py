"""The compiled EKF step (core/compiled_ekf.py) equals the estimator's general path, to the bit.

Three forms of the same step: ``Estimator.update``'s general path (the Python methods; what
runs with QUADFTC_JIT=0 or without numba), ``step_kernel`` run as plain Python, and
``step_kernel`` compiled. Closed-loop flights (the estimate drives the controllers, so any
difference would grow) with a 70 % rotor loss (spin, onset-gate events) and corrupted
samples mid-flight (NaN components, a lost quaternion: the kernel declines those steps and
the general path takes them) and a live change of the noise model must give the same
estimates, covariances and counters.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from quadftc_ros.core import compiled, compiled_ekf
from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.closed_loop import ClosedLoop
from quadftc_ros.core.ekf import Estimator, load_ekf_config
from quadftc_ros.core.sensors import SensorNoiseConfig
from quadftc_ros.core.simulator import FaultEvent, SimConfig

TRUTH = load_airframe(section='truth')
NOMINAL = load_airframe(section='nominal')
needs_jit = pytest.mark.skipif(not compiled.enabled(),
                               reason='numba not installed or QUADFTC_JIT=0')

#: step -> (field, index) set to NaN in that step's sample (the kernel must decline).
_CORRUPT = {40: ('gyro', 0), 41: ('gyro', 1), 90: ('position', 0), 91: ('velocity', 2),
            130: ('attitude', None), 131: ('gyro', None)}
#: At this step the noise model is swapped live (set_config: R, Q and the gate change).
_RETUNE_STEP = 250


class _Recorder:
    """Estimator wrapper: corrupts some samples, records every output, counts kernel steps."""

    def __init__(self, kernel) -> None:
        self.inner = Estimator(load_ekf_config(), NOMINAL)
        self.done = 0
        if kernel == 'general':
            self.inner._kernel = None
        else:
            step = compiled_ekf.step_kernel if kernel == 'python' else compiled_ekf.compiled_step()

            def counted(*args):
                out = step(*args)
                self.done += out[0] == compiled_ekf.DONE
                return out

            self.inner._kernel = counted
        self.rows: list[np.ndarray] = []
        self._step = 0

    def reset(self) -> None:
        self.inner.reset()

    def update(self, sample, motor_speeds):
        if self._step == _RETUNE_STEP:
            self.inner.set_config(replace(self.inner.config, gyro_std=0.004,
                                          onset_gate_sigma=3.5, angular_accel_std=0.01))
        corrupt = _CORRUPT.get(self._step)
        self._step += 1
        if corrupt is not None:
            name, index = corrupt
            values = np.array(getattr(sample, name), dtype=float)
            values[slice(None) if index is None else index] = math.nan
            setattr(sample, name, values)
        est = self.inner.update(sample, motor_speeds)
        self.rows.append(np.concatenate([
            [est.t, float(est.valid)], est.position, est.velocity, est.euler, est.euler_rates,
            est.body_rates, np.ravel(est.pose_covariance), np.ravel(est.twist_covariance)]))
        return est


def _fly(kernel: str, duration: float = 4.0) -> tuple[np.ndarray, _Recorder]:
    """A closed-loop hover with 70 % on motor 2 at 1.5 s; returns (outputs, recorder)."""
    recorder = _Recorder(kernel)
    cfg = SimConfig(initial_position=(0.0, 0.0, 2.0), seed=5,
                    fault_schedule=[FaultEvent(1.5, 2, 0.7)],
                    noise=SensorNoiseConfig(enabled=True))
    loop = ClosedLoop(cfg, airframe_truth=TRUTH, airframe_nominal=NOMINAL,
                      estimator=recorder, fault_detector='oracle',
                      rng=np.random.default_rng(5))
    loop.run(duration)
    est = recorder.inner
    final = np.concatenate([est.attitude_state, np.ravel(est.attitude_covariance),
                            np.ravel(est.horizontal_covariance),
                            [est.onset_events, est.rejected_components, est.stale_steps,
                             est.divergence_resets]])
    return np.vstack([*recorder.rows, np.resize(final, recorder.rows[0].shape)]), recorder


@pytest.fixture(scope='module')
def general():
    return _fly('general')


def test_kernel_as_python_equals_the_general_path_bit_for_bit(general):
    rows, recorder = _fly('python')
    assert np.array_equal(rows, general[0])
    # Not vacuous: the kernel did every step but the first and the six corrupted ones.
    assert recorder.done == len(recorder.rows) - 1 - len(_CORRUPT)
    assert recorder.inner.onset_events >= 3 and recorder.inner.rejected_components >= 6


@needs_jit
def test_compiled_kernel_equals_the_general_path_bit_for_bit(general):
    rows, recorder = _fly('compiled')
    assert np.array_equal(rows, general[0])
    assert recorder.done == len(recorder.rows) - 1 - len(_CORRUPT)


@needs_jit
def test_compiled_inverses_take_scipys_and_numpys_routes_or_decline():
    inverse = compiled_ekf.compiled_step()  # builds the namespace
    del inverse
    attitude = compiled_ekf._compiled_standin('_attitude_inverse')
    horizontal = compiled_ekf._compiled_standin('_horizontal_inverse')
    rng = np.random.default_rng(12)
    for _ in range(100):
        a, h = rng.standard_normal((12, 12)), rng.standard_normal((8, 12))
        S = h @ (a @ a.T) @ h.T + np.diag(rng.uniform(1e-5, 1e-3, 8))
        if np.array_equal(S, S.T):
            continue
        S_inv, ok = attitude(S)
        assert ok and np.array_equal(S_inv, scipy.linalg.inv(S))
        # Exactly symmetric: scipy inverts it by Cholesky, the kernel declines.
        assert not attitude(0.5 * (S + S.T))[1]
        Sh = S[:4, :4] + S[:4, :4].T
        Sh_inv, ok = horizontal(Sh)
        assert ok and np.array_equal(Sh_inv, np.linalg.inv(Sh))
    assert not attitude(np.diag([1.0, 2.0]))[1]                    # diagonal
    assert not attitude(np.array([[1.0, 0.5], [0.0, 2.0]]))[1]    # triangular
    assert not attitude(np.array([[1.0, math.nan], [0.3, 2.0]]))[1]
    assert not horizontal(np.array([[1.0, math.inf], [0.3, 2.0]]))[1]


def test_jit_disabled_leaves_the_general_path(monkeypatch):
    monkeypatch.setenv('QUADFTC_JIT', '0')
    monkeypatch.setattr(compiled_ekf, '_compiled_step_cache', [])
    assert compiled_ekf.compiled_step() is None
    assert Estimator(load_ekf_config(), NOMINAL)._kernel is None
