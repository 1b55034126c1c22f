"""core/battery.py: the equivalent-circuit pack and its cap on the rotor speed in the sim."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.battery import Battery, BatteryConfig
from quadftc_ros.core.simulator import SimConfig, Simulator

AF = load_airframe()


def test_a_full_4s_pack_rests_at_16v8_and_sags_by_r0_i_under_load():
    battery = Battery(BatteryConfig(enabled=True))
    assert battery.voltage == pytest.approx(16.8, abs=1e-12)
    v = battery.step(150.0, 0.01)
    # V I = P and V = OCV - R0 I (V1 still ~0 after one step).
    assert v * battery.current == pytest.approx(150.0, rel=1e-12)
    assert v == pytest.approx(16.8 - 0.03 * battery.current, rel=1e-12)
    assert 0.25 < 16.8 - v < 0.3   # 9.1 A through 30 mOhm


def test_charge_is_counted_and_the_rc_pair_follows_its_exact_step():
    cfg = BatteryConfig(enabled=True, capacity_ah=1.0, r0=0.0001)
    battery = Battery(cfg)
    dt = 1.0
    drawn = 0.0
    for _ in range(60):
        battery.step(100.0, dt)
        drawn += battery.current * dt
    # ~6 A for 60 s out of 1 A h: the charge is the current's integral (held per step).
    assert 1.0 - battery.soc == pytest.approx(drawn / 3600.0, rel=1e-12)
    tau = cfg.r1 * cfg.c1
    # Near-constant current: V1 ~ R1 I (1 - exp(-t / tau)) (I drifts by ~3 % as OCV falls).
    assert battery.v1 == pytest.approx(cfg.r1 * battery.current * (1 - math.exp(-60 / tau)),
                                       rel=0.03)


def test_power_beyond_the_pack_maximum_draws_the_maximum_power_current():
    battery = Battery(BatteryConfig(enabled=True))
    battery.step(1e6, 0.01)
    assert battery.current == pytest.approx(16.8 / (2 * 0.03), rel=1e-12)
    assert battery.voltage == pytest.approx(8.4, rel=1e-12)


@pytest.mark.parametrize('bad, match', [
    (dict(cells=0), 'cells'), (dict(capacity_ah=0.0), 'capacity'),
    (dict(initial_soc=1.5), 'initial_soc'), (dict(efficiency=1.2), 'efficiency')])
def test_invalid_packs_and_steps_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        BatteryConfig(**bad).validate()
    battery = Battery(BatteryConfig())
    with pytest.raises(ValueError, match='power'):
        battery.step(-1.0, 0.01)
    assert battery.soc == 1.0 and battery.current == 0.0


def test_sag_lowers_the_reachable_rotor_speed_and_the_battery_off_changes_nothing():
    def fly(battery: BatteryConfig, steps: int) -> Simulator:
        sim = Simulator(SimConfig(initial_position=(0.0, 0.0, 50.0), battery=battery), AF)
        for _ in range(steps):
            sim.step([1e4] * 4)   # full throttle: the speeds run to their cap
        return sim

    off = fly(BatteryConfig(), 50)
    assert off.battery is None
    np.testing.assert_allclose(off.state.rotor_speeds, AF.motor_speed_max, rtol=1e-5)
    half = fly(BatteryConfig(enabled=True, initial_soc=0.5), 50)
    scale = half.battery.voltage / 16.8
    # At half charge the pack rests at 15.28 V and sags further at full power.
    assert scale < 15.28 / 16.8
    np.testing.assert_allclose(half.state.rotor_speeds, AF.motor_speed_max * scale, rtol=2e-3)
    assert half.battery.current > 15.0   # full throttle: ~300 W
