"""FDI and EKF in wind (issue 21): compensated residual, its threshold, the adaptive walk.

Closed loop on the simulator core in Dryden turbulence (core/wind.py).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from quadftc_ros.core.closed_loop import ClosedLoop
from quadftc_ros.core.ekf import EkfConfig, Estimator
from quadftc_ros.core.fdi import FaultDetector, FdiConfig
from quadftc_ros.core.fdi_calibration import HOVER_POSITION, _configs, hover_setpoint
from quadftc_ros.core.simulator import FaultEvent, SimConfig
from quadftc_ros.core.wind import S500_ROTOR_INFLOW, WindConfig

EKF, FDI, TRUTH, NOMINAL = _configs(None)


class _Watched:
    def __init__(self, detector: FaultDetector) -> None:
        self.detector = detector
        self.last = None

    def reset(self) -> None:
        self.detector.reset()

    def update(self, est, wrench):
        self.last = self.detector.update(est, wrench)
        return self.last


def _fly(seconds: float, *, turbulence: str = 'moderate', seed: int = 21002,
         faults=(), legacy: bool = False, speed: float = 3.5):
    ekf, fdi = EKF, FDI
    if legacy:
        ekf = dataclasses.replace(ekf, turbulence_floor_std=1e3)
        fdi = dataclasses.replace(fdi, disturbance_samples=0)
    wind = WindConfig(speed=speed, direction_deg=40.0, turbulence=turbulence,
                      rotor_inflow=S500_ROTOR_INFLOW) if turbulence != 'calm' else WindConfig()
    estimator = Estimator(ekf, NOMINAL)
    watched = _Watched(FaultDetector(fdi, NOMINAL))
    loop = ClosedLoop(SimConfig(initial_position=HOVER_POSITION, seed=seed,
                                fault_schedule=list(faults), wind=wind),
                      airframe_truth=TRUTH, airframe_nominal=NOMINAL, estimator=estimator,
                      fault_detector=watched, setpoint_fn=hover_setpoint())
    first, thresholds, walks = None, [], []
    for _ in range(int(round(seconds / 0.01))):
        loop.step()
        thresholds.append(watched.detector.last_threshold)
        walks.append(estimator.turbulence_walk)
        if first is None and watched.last.any_detected:
            first = watched.last
    return first, watched.last, np.degrees(np.array(thresholds)), np.array(walks)


def test_new_fdi_and_ekf_settings_are_validated():
    with pytest.raises(ValueError, match='disturbance_samples'):
        FdiConfig(disturbance_samples=-1)
    with pytest.raises(ValueError, match='disturbance_sigma_samples'):
        FdiConfig(disturbance_sigma_samples=0)
    with pytest.raises(ValueError, match='turbulence_floor_std'):
        EkfConfig(turbulence_floor_std=0.0)
    assert FdiConfig.from_dict({'disturbance_samples': 2.0}).disturbance_samples == 2


def test_in_still_air_the_threshold_stays_the_papers_and_the_ekf_walk_the_configured():
    first, _, thresholds, walks = _fly(5.0, turbulence='calm')
    _, _, legacy, _ = _fly(5.0, turbulence='calm', legacy=True)
    assert first is None
    # 6 sigma of the still-air residual (0.02 deg/s) is far below the 2 deg/s: the same
    # thresholds, to the bit, as the detector without the disturbance model.
    np.testing.assert_array_equal(thresholds, legacy)
    assert np.max(thresholds) < 2.1
    np.testing.assert_array_equal(walks, 0.0)               # Q as configured


def test_moderate_turbulence_raises_today_s_detector_and_not_the_wind_aware_one():
    # The flight the campaign's first moderate run found: a false 8 % on motor 2 at 0.23 s.
    legacy, _, _, _ = _fly(3.0, legacy=True)
    assert legacy is not None
    first, _, thresholds, walks = _fly(10.0)
    assert first is None
    assert np.max(thresholds[50:]) > 2.2        # the threshold follows the disturbance
    # The EKF's walk follows the turbulence: raised whenever the gyro's one-step torque
    # change stands out of the still-air floor (part of this flight).
    raised = np.max(walks[50:], axis=1) > 0.0
    print(f'walk raised in {np.mean(raised):.2f} of the samples, up to {np.max(walks):.1f}')
    assert np.mean(raised) > 0.1 and np.max(walks) > 5.0   # 0.15 and 52 measured


@pytest.mark.parametrize('motor, loss', [(1, 0.3), (0, 0.4)])
def test_a_fault_in_moderate_turbulence_is_isolated_in_two_samples_with_its_size(motor, loss):
    t_fault = 3.0
    first, last, _, _ = _fly(t_fault + 0.3, faults=[FaultEvent(t_fault, motor, loss)])
    assert first is not None
    assert np.flatnonzero(first.detected).tolist() == [motor]
    # Confirmed by the second sample in a disturbance: 20 ms.
    assert first.detected_at[motor] - t_fault == pytest.approx(0.02, abs=1e-9)
    # Within 6 pp: the turbulence's own one-step change sits in the magnitude samples.
    assert 1.0 - last.effectiveness[motor] == pytest.approx(loss, abs=0.06)
    assert math.isfinite(last.detected_at[motor])


@pytest.mark.parametrize('t_fault, loss', [(2.005, 0.1), (2.008, 0.15), (2.0, 0.4)])
def test_still_air_faults_are_found_as_by_the_still_air_detector_off_grid_too(t_fault, loss):
    # A fault starting inside a step shows part of its jump in the first sample: that one
    # large sample must not engage the disturbance model (the 10 % off-grid runs).
    faults = [FaultEvent(t_fault, 1, loss)]
    new, new_last, _, _ = _fly(t_fault + 0.3, turbulence='calm', faults=faults)
    old, old_last, _, _ = _fly(t_fault + 0.3, turbulence='calm', faults=faults, legacy=True)
    assert new is not None and old is not None
    np.testing.assert_array_equal(new.detected_at, old.detected_at)
    np.testing.assert_array_equal(new_last.effectiveness, old_last.effectiveness)
