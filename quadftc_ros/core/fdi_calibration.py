"""FDI calibration (the project's own Table 2, paper Sec 4.5) and headless fault runs.

``quadftc calibrate-fdi`` (``calibrate``; the command-line shell is
quadftc_ros/tools/calibrate_fdi.py) does what the paper did to build its Table 2: it flies
the simulator core at hover (the headless closed loop of core/closed_loop.py with the EKF,
sensor noise on), injects a 10-50 % loss on each motor in turn, measures the EKF's
one-sample rate jump at the first sample after the fault, averages over several noise
seeds and writes config/fdi_table.yaml, with the paper's values and sign convention next
to the project's. The same helpers run the fault and nominal flights of
bench/fdi_campaign.py and of the FDI unit tests.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from quadftc_ros.core.airframe import Airframe, default_config_dir, load_airframe
from quadftc_ros.core.closed_loop import ClosedLoop
from quadftc_ros.core.ekf import EkfConfig, Estimator, load_ekf_config
from quadftc_ros.core.fdi import ISOLATION, FaultDetector, FdiConfig, load_fdi_config
from quadftc_ros.core.simulator import FaultEvent, SimConfig
from quadftc_ros.core.types import FaultEstimate, Setpoint

__all__ = ['PAPER_TABLE2_DPS', 'PAPER_SIGNS', 'FaultRun', 'hover_setpoint',
           'manoeuvre_setpoint', 'aggressive_setpoint', 'make_loop', 'run_fault',
           'run_nominal', 'measure_jump', 'calibrate', 'write_table']

#: The paper's Table 2: one-sample rate jump [deg/s] at hover, Ts = 0.01 s, per loss.
PAPER_TABLE2_DPS = {0.1: 2.55, 0.2: 5.10, 0.3: 7.66, 0.4: 9.87, 0.5: 12.62}
#: The paper's signs per motor (its body axes): (axis name, sign of the jump).
PAPER_SIGNS = (('q', -1), ('p', +1), ('q', +1), ('p', -1))
#: Hover altitude of the calibration and campaign flights [m].
HOVER_POSITION = (0.0, 0.0, 2.0)


def hover_setpoint(position: Sequence[float] = HOVER_POSITION) -> Callable[[float], Setpoint]:
    """Hold ``position`` [m, map] at yaw 0."""
    target = np.asarray(position, dtype=float)
    return lambda t: Setpoint(t=t, position=target.copy())


def manoeuvre_setpoint(t: float, *, radius: float = 1.5, omega: float = 0.5,
                       heading_rate: float = 0.2) -> Setpoint:
    """The paper's scenario type: moving (x, y, h) setpoints and a constant heading rate.

    A circle of ``radius`` [m] at ``omega`` [rad/s] around the hover point, altitude
    oscillating by 0.5 m, heading turning at ``heading_rate`` [rad/s]; velocity and
    acceleration feed-forward are the exact derivatives.
    """
    x0, y0, z0 = HOVER_POSITION
    w, wz = omega, 0.3
    position = np.array([x0 + radius * math.sin(w * t), y0 + radius * (1.0 - math.cos(w * t)),
                         z0 + 0.5 * math.sin(wz * t)])
    velocity = np.array([radius * w * math.cos(w * t), radius * w * math.sin(w * t),
                         0.5 * wz * math.cos(wz * t)])
    acceleration = np.array([-radius * w * w * math.sin(w * t), radius * w * w * math.cos(w * t),
                             -0.5 * wz * wz * math.sin(wz * t)])
    return Setpoint(t=t, position=position, velocity=velocity, acceleration=acceleration,
                    yaw=heading_rate * t, yaw_rate=heading_rate)


def aggressive_setpoint(seed: int, *, step_period: float = 4.0,
                        step_size: float = 2.0) -> Callable[[float], Setpoint]:
    """Manoeuvre plus random setpoint steps (``step_size`` [m] every ``step_period`` [s])."""
    rng = np.random.default_rng(seed)
    offsets = rng.uniform(-step_size, step_size, size=(64, 3))
    offsets[:, 2] *= 0.5

    def setpoint(t: float) -> Setpoint:
        sp = manoeuvre_setpoint(t)
        index = int(t // step_period) % len(offsets)
        sp.position = sp.position + (offsets[index] if t >= step_period else 0.0)
        return sp

    return setpoint


class _Watched:
    """The FaultDetector as the loop calls it, keeping its last output for the caller."""

    def __init__(self, detector: FaultDetector) -> None:
        self.detector = detector
        self.last: FaultEstimate | None = None

    def reset(self) -> None:
        self.detector.reset()
        self.last = None

    def update(self, est, previous_wrench) -> FaultEstimate:
        self.last = self.detector.update(est, previous_wrench)
        return self.last


@dataclass
class FaultRun:
    """Outcome of one fault flight.

    Attributes:
        motor: faulty motor index 0..3; loss: injected f [-]; t_fault [s];
        manoeuvre: True if flown on the moving setpoints.
        detected_motor: index of the first motor flagged, or -1.
        delay: detected_at - t_fault [s] (NaN if not detected).
        effectiveness: estimated effectiveness of the flagged motor (NaN if none).
        false_motors: number of other motors flagged.

    """

    motor: int
    loss: float
    t_fault: float
    manoeuvre: bool
    detected_motor: int
    delay: float
    effectiveness: float
    false_motors: int

    @property
    def magnitude_error_pp(self) -> float:
        """|estimated - true loss| in percentage points (NaN if not detected)."""
        if self.detected_motor != self.motor:
            return math.nan
        return 100.0 * abs((1.0 - self.effectiveness) - min(self.loss, 1.0))


def _configs(config_dir: Path | None) -> tuple[EkfConfig, FdiConfig, Airframe, Airframe]:
    directory = Path(config_dir) if config_dir else default_config_dir()
    return (load_ekf_config(directory / 'ekf.yaml'), load_fdi_config(directory / 'fdi.yaml'),
            load_airframe(directory / 'airframe.yaml', 'truth'),
            load_airframe(directory / 'airframe.yaml', 'nominal'))


def make_loop(*, seed: int, setpoint_fn: Callable[[float], Setpoint] | None = None,
              faults: Sequence[FaultEvent] = (), with_fdi: bool = True,
              config_dir: Path | None = None) -> tuple[ClosedLoop, Estimator,
                                                        _Watched | None]:
    """Closed loop (adaptive NDI rate loop) with the project's EKF and FDI at hover height.

    The rate loop consumes the FDI's output one step later (fault-aware mixing, Eq 47), as
    in the node graph. Sensor noise is on, seeded by ``seed``.
    """
    ekf_cfg, fdi_cfg, truth, nominal = _configs(config_dir)
    estimator = Estimator(ekf_cfg, nominal)
    detector = _Watched(FaultDetector(fdi_cfg, nominal)) if with_fdi else None
    sim_config = SimConfig(initial_position=HOVER_POSITION, seed=seed,
                           fault_schedule=list(faults))
    loop = ClosedLoop(sim_config, airframe_truth=truth, airframe_nominal=nominal,
                      estimator=estimator, fault_detector=detector,
                      setpoint_fn=setpoint_fn or hover_setpoint())
    return loop, estimator, detector


def run_fault(motor: int, loss: float, t_fault: float, *, manoeuvre: bool, seed: int,
              after: float = 0.5, config_dir: Path | None = None) -> FaultRun:
    """Fly to ``t_fault`` [s], inject ``loss`` on ``motor`` (0..3), fly ``after`` [s] more."""
    loop, _, detector = make_loop(
        seed=seed, setpoint_fn=manoeuvre_setpoint if manoeuvre else None,
        faults=[FaultEvent(t=t_fault, motor_index=motor, loss=loss)], config_dir=config_dir)
    steps = int(round((t_fault + after) / loop.sim.output_period))
    first_alarm = None
    fault = None
    for _ in range(steps):
        loop.step()
        fault = detector.last
        if first_alarm is None and fault.any_detected:
            first_alarm = fault
    if first_alarm is None:
        return FaultRun(motor, loss, t_fault, manoeuvre, -1, math.nan, math.nan, 0)
    flagged = np.flatnonzero(first_alarm.detected)
    detected_motor = int(flagged[np.argmin(first_alarm.detected_at[flagged])])
    final = fault.effectiveness[detected_motor]
    return FaultRun(motor, loss, t_fault, manoeuvre, detected_motor,
                    float(first_alarm.detected_at[detected_motor] - t_fault), float(final),
                    int(np.count_nonzero(fault.detected)) - 1 + int(detected_motor != motor))


def run_nominal(duration: float, *, seed: int, config_dir: Path | None = None) -> int:
    """Fault-free noisy flight with aggressive setpoint steps; returns motors flagged."""
    loop, _, detector = make_loop(seed=seed, setpoint_fn=aggressive_setpoint(seed),
                                  config_dir=config_dir)
    loop.run(duration)
    return int(np.count_nonzero(detector.last.detected))


def measure_jump(motor: int, loss: float, *, seed: int, t_fault: float = 1.0,
                 config_dir: Path | None = None) -> float:
    """The EKF's one-sample jump [rad/s] on the faulty motor's axis at hover (signed)."""
    loop, estimator, _ = make_loop(seed=seed, with_fdi=False,
                                   faults=[FaultEvent(t=t_fault, motor_index=motor, loss=loss)],
                                   config_dir=config_dir)
    ts = loop.sim.output_period
    k = int(round(t_fault / ts))
    if abs(k * ts - t_fault) > 1e-9:
        raise ValueError(f't_fault must be a multiple of Ts = {ts} s, got {t_fault}')
    loop.run(t_fault + 2.5 * ts)
    log = loop.log()
    axis = ISOLATION[motor][0]
    rates = log.est_body_rates[:, axis]
    return float(rates[k + 1] - rates[k])


def calibrate(losses: Sequence[float] = (0.1, 0.2, 0.3, 0.4, 0.5), seeds: int = 64,
              config_dir: Path | None = None) -> dict:
    """Measure the table: mean EKF jump [deg/s] per motor and loss over ``seeds`` seeds."""
    motors = {}
    for motor in range(4):
        axis, sign = ISOLATION[motor]
        rows = {}
        for loss in losses:
            # Seed and fault step both vary, so that the gyro noise of the fault sample
            # (which the one-sample jump passes through, by design) averages out.
            jumps = [measure_jump(motor, loss, seed=s, t_fault=0.5 + 0.03 * s,
                                  config_dir=config_dir) for s in range(seeds)]
            mean = math.degrees(float(np.mean(jumps)))
            rows[f'{loss:.2f}'] = {'jump_dps': round(mean, 3),
                                   'jump_std_dps': round(math.degrees(float(np.std(jumps))), 3)}
        motors[f'motor_{motor + 1}'] = {'axis': 'pq'[axis], 'sign': int(sign), 'jumps': rows}
    worst = 0.0
    for motor in motors.values():
        for loss, row in motor['jumps'].items():
            paper = PAPER_TABLE2_DPS.get(round(float(loss), 2))
            if paper is not None:
                row['paper_dps'] = paper
                row['rel_err_vs_paper'] = round(abs(abs(row['jump_dps']) - paper) / paper, 4)
                worst = max(worst, row['rel_err_vs_paper'])
    return {'ts_s': 0.01, 'seeds': seeds, 'condition': 'hover at 2 m, sensor noise on, EKF rates',
            'convention': 'FLU body (REP-103): motor 1 front dq>0, 2 left dp<0, 3 rear dq<0, '
                          '4 right dp>0; the paper\'s Table 2 has the opposite signs',
            'paper_signs': {f'motor_{i + 1}': f'd{a} {"<" if s < 0 else ">"} 0'
                            for i, (a, s) in enumerate(PAPER_SIGNS)},
            'max_rel_err_vs_paper': round(worst, 4), 'motors': motors}


def write_table(table: dict, path: str | Path) -> None:
    """Write the calibration as YAML with a header comment."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write('# The project\'s Table 2 (quadftc calibrate-fdi): EKF one-sample rate jump\n'
                     '# [deg/s] at the first sample after a loss injected at hover. Generated,\n'
                     '# do not edit by hand; docs/fdi.md shows it next to the paper\'s.\n')
        yaml.safe_dump(table, stream, sort_keys=False)
