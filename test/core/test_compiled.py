"""The compiled simulator kernel (core/compiled.py, dynamics.integrate_period) equals Python.

Three forms of the same period must give the same states to the bit: the simulator's
substep loop (used for fault events and ground contact), integrate_period as plain Python
(the fallback without numba, or with QUADFTC_JIT=0), and integrate_period compiled.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadftc_ros.core import compiled, dynamics
from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.simulator import FaultEvent, SimConfig, Simulator

AIRFRAME = load_airframe(section='truth')


def _fly(integrate, steps: int = 400) -> list[tuple[float, ...]]:
    """States of a flight with a fault inside a substep, a climb, a drop and a touchdown."""
    sim = Simulator(SimConfig(initial_position=(0.0, 0.0, 0.3), seed=2,
                              fault_schedule=[FaultEvent(0.5037, 1, 0.3)]), AIRFRAME)
    sim._integrate = integrate
    rng = np.random.default_rng(8)
    states = []
    for k in range(steps):
        level = 1.05 if k < 150 else 0.6  # climb, then fall to the ground
        sim.step(AIRFRAME.hover_speed * (level + 0.05 * rng.standard_normal(4)))
        states.append(sim._x)
    assert sim.touchdown is not None
    return states


def _loop_only(*_args):
    """An integrator that declines every period: the simulator's own substep loop runs."""
    return None, False


def test_python_period_equals_the_substep_loop_bit_for_bit():
    assert _fly(dynamics.integrate_period) == _fly(_loop_only)


@pytest.mark.skipif(not compiled.enabled(), reason='numba not installed or QUADFTC_JIT=0')
def test_compiled_period_equals_python_bit_for_bit():
    assert _fly(dynamics.period_integrator()) == _fly(dynamics.integrate_period)


@pytest.mark.skipif(not compiled.enabled(), reason='numba not installed or QUADFTC_JIT=0')
def test_compiled_kernel_equals_python_on_random_periods():
    params = dynamics.params_from_airframe(AIRFRAME)
    rng = np.random.default_rng(9)
    decay = tuple(np.exp(-30.0 * 0.0005 * np.arange(21)).tolist())
    kernel = dynamics.period_integrator()
    for _ in range(200):
        quat = rng.standard_normal(4)
        quat /= np.linalg.norm(quat)
        x = tuple([*rng.uniform(-5, 5, 3), *rng.uniform(-3, 3, 3), *quat,
                   *rng.uniform(-20, 20, 3)])
        x = tuple(float(v) for v in x)
        targets = tuple(rng.uniform(0.0, 470.0, 4).tolist())
        gaps = tuple(rng.uniform(-200.0, 200.0, 4).tolist())
        eff = tuple(rng.uniform(0.0, 1.0, 4).tolist())
        args = (params, x, 0.001, decay, targets, gaps, eff, 10, -100.0)
        assert kernel(*args) == dynamics.integrate_period(*args)


def test_jit_can_be_disabled_from_the_environment(monkeypatch):
    monkeypatch.setenv('QUADFTC_JIT', '0')
    assert compiled.jit() is None
    assert not compiled.enabled()
