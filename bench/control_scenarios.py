"""Control acceptance scenarios (issue 4) on the headless closed loop with the EKF and FDI.

Every run: the simulator with sensor noise on, the project's EKF (config/ekf.yaml), the
graph's step pipelining (core/closed_loop.py), the paper's kind of reference (position
waypoints in x, y, h with a constant heading rate, minimum-jerk segments) and a fault at
t = 10 s. Prints one line per scenario and, last, one JSON object with the issue's fields.

    .venv/bin/python bench/control_scenarios.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadftc_ros.core.airframe import default_config_dir, load_airframe
from quadftc_ros.core.closed_loop import ClosedLoop, ClosedLoopLog, rms  # noqa: E402
from quadftc_ros.core.ekf import Estimator, load_ekf_config  # noqa: E402
from quadftc_ros.core.fdi import FaultDetector, load_fdi_config  # noqa: E402
from quadftc_ros.core.frames import wrap_angle  # noqa: E402
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.position_control import WaypointReference  # noqa: E402
from quadftc_ros.core.sensors import SensorNoiseConfig  # noqa: E402
from quadftc_ros.core.simulator import FaultEvent, SimConfig  # noqa: E402
from quadftc_ros.core.types import Setpoint  # noqa: E402

TRUTH = load_airframe(section='truth')
NOMINAL = load_airframe(section='nominal')
T_FAULT = 10.0
START = (0.0, 0.0, 2.0)
#: x, y, h waypoints [m, map], 4 s minimum-jerk segments, heading rate 0.1 rad/s.
WAYPOINTS = [START, (2.0, 0.0, 3.0), (2.0, 2.0, 3.0), (0.0, 2.0, 2.5), (0.0, 0.0, 2.0),
             (1.0, 1.0, 2.5)]
SEGMENT_S = 4.0
YAW_RATE = 0.1
RECOVERY_M = 0.10


def reference() -> WaypointReference:
    """The tracked trajectory (same for every scenario)."""
    return WaypointReference(WAYPOINTS, segment_s=SEGMENT_S, yaw_rate=YAW_RATE)


def run(*, motor: int | None = None, loss: float = 0.0, fdi: bool = True,
        rate_controller: str = 'adaptive_ndi', duration: float = 20.0,
        seed: int = 1, setpoint_fn=None, return_loop: bool = False, noise: bool = True,
        rate_settings: dict | None = None, start=START):
    """One closed-loop run; ``motor`` is 1..4 (None = no fault).

    ``noise``: False makes every sensor exact (to separate what the sensors cost from what
    the loops do). ``rate_settings``: rate_controller parameters that replace the shipped
    ones (config/rate_controller.yaml). Returns the log (and the ClosedLoop when
    ``return_loop``).
    """
    faults = [] if motor is None else [FaultEvent(T_FAULT, motor - 1, loss)]
    cfg = SimConfig(initial_position=start, seed=seed, fault_schedule=faults,
                    noise=SensorNoiseConfig(enabled=noise))
    rate_config = {**load_node_parameters('rate_controller'), **(rate_settings or {})}
    config_dir = default_config_dir()
    estimator = Estimator(load_ekf_config(config_dir / 'ekf.yaml'), NOMINAL)
    detector = FaultDetector(load_fdi_config(config_dir / 'fdi.yaml'), NOMINAL) if fdi \
        else None
    loop = ClosedLoop(cfg, airframe_truth=TRUTH, airframe_nominal=NOMINAL,
                      rate_controller=rate_controller, estimator=estimator,
                      fault_detector=detector, setpoint_fn=setpoint_fn or reference(),
                      rng=np.random.default_rng(seed), rate_config=rate_config)
    log = loop.run(duration)
    return (log, loop) if return_loop else log


def descent_after_fault(descent_rate: float = 0.5):
    """Setpoints of what the supervisor does on a large loss.

    Stop the mission at the fault, hold x, y and the heading, and descend at
    ``descent_rate`` [m/s] to the ground.
    """
    ref = reference()
    at_fault = ref(T_FAULT)

    def setpoint(t: float) -> Setpoint:
        if t < T_FAULT:
            return ref(t)
        z = max(0.0, at_fault.position[2] - descent_rate * (t - T_FAULT))
        moving = z > 0.0
        return Setpoint(t=t, position=np.array([*at_fault.position[:2], z]),
                        velocity=np.array([0.0, 0.0, -descent_rate if moving else 0.0]),
                        yaw=at_fault.yaw)
    return setpoint


#: The rate loop's reference-model option (docs/control.md, Gain choice), against the shipped
#: first-order model.
SECOND_ORDER_REFERENCE = {'ndi_reference_model': ['second_order', 'second_order', 'first_order'],
                          'ndi_reference_time_constant': [0.08, 0.08, 0.15]}
HOP_START_S = 3.0


def short_hop(distance_m: float = 0.016, duration_s: float = 0.26):
    """Setpoints of a jerky plan switch at hover (2 m).

    A minimum-jerk hop of ``distance_m`` in x and -``distance_m`` in y in ``duration_s`` at
    t = 3 s, with its velocity and acceleration: +-1.4 m/s^2 within a quarter of a second,
    like the short segment the supervisor flew in the demo when its climb ended (a plan
    switch at 7.6 s). Such a command excites the rate loop's lightly damped rotor-lag mode.
    """
    def setpoint(t: float) -> Setpoint:
        s = min(max((t - HOP_START_S) / duration_s, 0.0), 1.0)
        moving = 0.0 < s < 1.0
        pos = distance_m * (10 * s**3 - 15 * s**4 + 6 * s**5)
        vel = distance_m * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration_s if moving else 0.0
        acc = distance_m * (60 * s - 180 * s**2 + 120 * s**3) / duration_s**2 if moving \
            else 0.0
        along = np.array([1.0, -1.0, 0.0])
        return Setpoint(t=t, position=np.array([0.0, 0.0, 2.0]) + pos * along,
                        velocity=vel * along, acceleration=acc * along, yaw=0.0)
    return setpoint


def hop_response(log: ClosedLoopLog) -> dict:
    """Peak roll/pitch rate after the hop, and how much ringing is left 0.34-2 s after it."""
    rates = np.degrees(log.body_rates[:, :2])
    return {'max_rate_degps': float(np.abs(rates[log.window(HOP_START_S)]).max()),
            'ringing_rms_degps': rms(rates[log.window(HOP_START_S + 0.6,
                                                      HOP_START_S + 2.0)].ravel())}


def metrics(log: ClosedLoopLog) -> dict:
    """Post-fault figures: tilt, altitude drop, recovery time, position RMSE, yaw error."""
    after = log.window(T_FAULT)
    error = log.position_error()
    tilt = np.degrees(np.abs(log.euler[:, :2]).max(axis=1))
    alt_drop = float(np.max(log.sp_position[after, 2] - log.position[after, 2]))
    outside = np.where(after & (error > RECOVERY_M))[0]
    recovery = float(log.t[outside[-1]] + 0.01 - T_FAULT) if outside.size else 0.0
    yaw_err = np.degrees(np.abs([wrap_angle(a - b) for a, b in
                                 zip(log.euler[:, 2], log.sp_yaw, strict=True)]))
    detected = np.where(after & np.any(log.effectiveness < 1.0, axis=1))[0]
    return {
        'max_tilt_deg': float(tilt[after].max()),
        'max_alt_drop_m': max(alt_drop, 0.0),
        'recovery_s': recovery,
        'post_fault_pos_rmse_m': rms(error[after]),
        'pre_fault_pos_rmse_m': rms(error[log.window(3.0, T_FAULT)]),
        'max_yaw_err_deg': float(yaw_err[after].max()),
        'final_yaw_err_deg': float(yaw_err[-100:].max()),
        'fdi_used_at_s': float(log.t[detected[0]]) if detected.size else math.nan,
        'estimated_effectiveness': [round(float(v), 3) for v in log.effectiveness[-1]],
    }


def fault_deviation(faulty: ClosedLoopLog, clean: ClosedLoopLog,
                    axes: slice = slice(0, 3)) -> float:
    """RMS after the fault of |p_faulty - p_clean| [m] (same seed, same rate loop).

    ``axes``: which position components (x, y, z) count; slice(0, 2) is the horizontal
    part, the one a rate loop moves (through the tilt), without the altitude dip that the
    thrust loss causes before the FDI and the mixer restore the thrust (shared by both
    rate loops).
    """
    after = faulty.window(T_FAULT)
    offset = faulty.position[after, axes] - clean.position[after, axes]
    return rms(np.linalg.norm(offset, axis=1))


def survival(log: ClosedLoopLog, touchdown, limit_deg: float = 30.0) -> dict:
    """Large loss with a descent: roll/pitch bound, spin rate, arrival on the ground.

    ``bounded_for_s``: time after the fault until the tilt first exceeds ``limit_deg`` in
    the air, or until touchdown.
    """
    after = log.window(T_FAULT)
    tilt = np.degrees(np.abs(log.euler[:, :2]).max(axis=1))
    airborne = log.position[:, 2] > 0.05
    bad = np.where(after & airborne & (tilt > limit_deg))[0]
    landed = np.where(after & ~airborne)[0]
    end_air = log.t[landed[0]] if landed.size else log.t[-1] + 0.01
    end = min(log.t[bad[0]], end_air) if bad.size else end_air
    ok = after & (log.t < end)
    spin = np.abs(log.body_rates[ok & log.window(T_FAULT + 2.0), 2])
    return {
        'bounded_for_s': float(end - T_FAULT),
        'reached_ground_upright': bool(landed.size and not bad.size),
        'max_tilt_deg': float(tilt[ok].max()) if ok.any() else math.nan,
        'spin_rate_radps': float(np.mean(spin)) if spin.size else math.nan,
        'max_alt_error_m': float(np.max(np.abs(log.sp_position[ok, 2] - log.position[ok, 2]))),
        'max_horizontal_error_m': float(np.max(np.linalg.norm(
            log.sp_position[ok, :2] - log.position[ok, :2], axis=1))),
        # Sink rate when the vehicle comes within 5 cm of the ground (it may then hover
        # there, without a touchdown, on a descent setpoint that ends at z = 0).
        'arrival_speed_mps': float(-log.velocity[landed[0], 2]) if landed.size else math.nan,
        'touchdown_speed_mps': float(-touchdown.vertical_speed) if touchdown else math.nan,
        'touchdown_tilt_deg': float(math.degrees(touchdown.tilt)) if touchdown else math.nan,
    }


def _finite(value):
    """NaN -> None recursively, so that the summary is strict JSON."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _fmt(d: dict) -> str:
    return ' '.join(f'{k}={v:.3f}' if isinstance(v, float) else f'{k}={v}'
                    for k, v in d.items())


def main(argv=None) -> int:
    """Run every scenario and print the summary JSON last."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='motors 1 and 2 only, 15 s runs')
    args = parser.parse_args(argv)
    # filterpy warns on near-singular innovations after a crash (100 % loss); not data.
    warnings.filterwarnings('ignore', module='filterpy')
    duration = 15.0 if args.quick else 20.0
    motors = (1, 2) if args.quick else (1, 2, 3, 4)
    wall = time.monotonic()
    scenarios: dict[str, dict] = {}

    # Runs that several figures share are made once: the shipped loop's fault-free run,
    # its 30 % run with FDI and its fault-free run with exact sensors.
    nominal_log = run(duration=duration)
    nominal = metrics(nominal_log)
    scenarios['nominal'] = {'pos_rmse_m': nominal['pre_fault_pos_rmse_m'],
                            'pos_rmse_after_10s_m': nominal['post_fault_pos_rmse_m'],
                            'max_yaw_err_deg': nominal['max_yaw_err_deg']}
    print('nominal', _fmt(scenarios['nominal']), flush=True)

    for loss in (0.05, 0.10):
        m = metrics(run(motor=2, loss=loss, fdi=False, duration=duration))
        scenarios[f'no_fdi_m2_{int(loss * 100)}pct'] = m
        print(f'no FDI, motor 2, {loss:.0%}:', _fmt(m), flush=True)

    fault_runs = []
    for motor in motors:
        for loss in (0.1, 0.2, 0.3, 0.4, 0.5):
            m = metrics(run(motor=motor, loss=loss, duration=duration))
            scenarios[f'fdi_m{motor}_{int(loss * 100)}pct'] = m
            fault_runs.append(m)
            print(f'FDI, motor {motor}, {loss:.0%}:', _fmt(m), flush=True)

    fig11 = {}
    # Fault-free runs of each rate loop (same seed): the post-fault deviation from them is
    # the part of the error the fault caused (each loop's own tracking error removed).
    clean = {'adaptive_ndi': nominal_log, 'pid': run(rate_controller='pid', duration=duration)}
    # The same window of the fault-free runs: what each loop's error is when the fault
    # costs nothing. PID RMSE / this adaptive figure is the ratio a perfect fault response
    # of the adaptive loop would reach (its ceiling with these outer loops and sensors).
    fault_free = {name: metrics(clean[name])['post_fault_pos_rmse_m'] for name in clean}
    for fdi, tag in ((True, ''), (False, '_no_fdi')):
        for loss in (0.3, 0.4, 0.5):
            logs = {name: run(motor=1, loss=loss, fdi=fdi, rate_controller=name,
                              duration=duration) for name in ('adaptive_ndi', 'pid')}
            if fdi and loss == 0.3:
                fault_log_30 = logs['adaptive_ndi']
            ada, pid = metrics(logs['adaptive_ndi']), metrics(logs['pid'])
            dev = {name: fault_deviation(logs[name], clean[name]) for name in logs}
            dev_xy = {name: fault_deviation(logs[name], clean[name], slice(0, 2))
                      for name in logs}
            key = f'{int(loss * 100)}pct{tag}'
            fig11[key] = {
                'adaptive_rmse_m': ada['post_fault_pos_rmse_m'],
                'pid_rmse_m': pid['post_fault_pos_rmse_m'],
                'ratio': pid['post_fault_pos_rmse_m'] / ada['post_fault_pos_rmse_m'],
                'adaptive_fault_deviation_rms_m': dev['adaptive_ndi'],
                'pid_fault_deviation_rms_m': dev['pid'],
                'deviation_ratio': dev['pid'] / dev['adaptive_ndi'],
                'horizontal_deviation_ratio': dev_xy['pid'] / dev_xy['adaptive_ndi'],
                'adaptive_fault_free_rmse_m': fault_free['adaptive_ndi'],
                'pid_fault_free_rmse_m': fault_free['pid'],
                'ratio_ceiling': pid['post_fault_pos_rmse_m'] / fault_free['adaptive_ndi'],
                'adaptive_max_tilt_deg': ada['max_tilt_deg'],
                'pid_max_tilt_deg': pid['max_tilt_deg'],
                'pid_recovery_s': pid['recovery_s'], 'adaptive_recovery_s': ada['recovery_s']}
            print(f'Fig 11, motor 1, {loss:.0%}, FDI {fdi}:', _fmt(fig11[key]), flush=True)
    # The same comparison with exact sensors: how much of each loop's error is the sensor
    # noise (shared by both) rather than the loop.
    exact, exact_logs = {}, {}
    for name in ('adaptive_ndi', 'pid'):
        exact_logs[name] = run(rate_controller=name, duration=duration, noise=False)
        exact[name] = {
            'fault_free_rmse_m': metrics(exact_logs[name])['post_fault_pos_rmse_m'],
            'post_fault_rmse_m': metrics(run(motor=1, loss=0.3, rate_controller=name,
                                             duration=duration,
                                             noise=False))['post_fault_pos_rmse_m']}
    fig11['30pct_noise_free'] = {
        'adaptive_rmse_m': exact['adaptive_ndi']['post_fault_rmse_m'],
        'pid_rmse_m': exact['pid']['post_fault_rmse_m'],
        'ratio': exact['pid']['post_fault_rmse_m'] / exact['adaptive_ndi']['post_fault_rmse_m'],
        'adaptive_fault_free_rmse_m': exact['adaptive_ndi']['fault_free_rmse_m'],
        'pid_fault_free_rmse_m': exact['pid']['fault_free_rmse_m']}
    print('Fig 11, motor 1, 30%, FDI True, exact sensors:', _fmt(fig11['30pct_noise_free']),
          flush=True)
    scenarios['fig11'] = fig11

    # The reference-model option: tracking and Fig. 11 against the response to a jerky plan
    # switch (the shipped first-order model is the reference for both).
    study = {}
    shipped_runs = {'nominal': nominal_log, 'fault': fault_log_30,
                    'exact': exact_logs['adaptive_ndi']}
    for model, settings in (('first_order', None), ('second_order', SECOND_ORDER_REFERENCE)):
        runs = shipped_runs if settings is None else {
            'nominal': run(duration=duration, rate_settings=settings),
            'fault': run(motor=1, loss=0.3, duration=duration, rate_settings=settings),
            'exact': run(duration=duration, rate_settings=settings, noise=False)}
        runs['hop'] = run(duration=6.0, rate_settings=settings, setpoint_fn=short_hop(),
                          start=(0.0, 0.0, 2.0))
        post = metrics(runs['fault'])['post_fault_pos_rmse_m']
        study[model] = {
            'nominal_pos_rmse_m': metrics(runs['nominal'])['pre_fault_pos_rmse_m'],
            'nominal_pos_rmse_exact_sensors_m': metrics(runs['exact'])['pre_fault_pos_rmse_m'],
            'post_fault_rmse_30pct_m': post,
            'pid_vs_this_rmse_ratio_30pct': fig11['30pct']['pid_rmse_m'] / post,
            **{f'hop_{k}': v for k, v in hop_response(runs['hop']).items()}}
        print(f'reference model {model}:', _fmt(study[model]), flush=True)
    scenarios['reference_model_study'] = study

    large = {}
    for loss in (0.6, 0.7, 0.8, 0.9, 1.0):
        log, loop = run(motor=2, loss=loss, duration=duration,
                        setpoint_fn=descent_after_fault(), return_loop=True)
        s = survival(log, loop.sim.touchdown)
        large[f'm2_{int(loss * 100)}pct'] = s
        print(f'large loss, motor 2, {loss:.0%}:', _fmt(s), flush=True)
    scenarios['large_loss'] = large

    summary = {
        'nominal_pos_rmse_m': nominal['pre_fault_pos_rmse_m'],
        'nominal_max_yaw_err_deg': nominal['max_yaw_err_deg'],
        'max_tilt_deg_10_50pct': max(m['max_tilt_deg'] for m in fault_runs),
        'max_alt_drop_m_10_50pct': max(m['max_alt_drop_m'] for m in fault_runs),
        'recovery_s_max': max(m['recovery_s'] for m in fault_runs),
        'adaptive_vs_pid_rmse_ratio_30pct': fig11['30pct']['ratio'],
        'adaptive_vs_pid_rmse_ratio_30pct_no_fdi': fig11['30pct_no_fdi']['ratio'],
        'adaptive_vs_pid_rmse_ratio_30pct_noise_free': fig11['30pct_noise_free']['ratio'],
        'adaptive_vs_pid_fault_deviation_ratio_30pct': fig11['30pct']['deviation_ratio'],
        'adaptive_vs_pid_horizontal_fault_deviation_ratio_30pct':
            fig11['30pct']['horizontal_deviation_ratio'],
        'adaptive_vs_pid_rmse_ratio_30pct_ceiling': fig11['30pct']['ratio_ceiling'],
        'adaptive_vs_pid_rmse_ratio_30pct_second_order_reference':
            study['second_order']['pid_vs_this_rmse_ratio_30pct'],
        'wall_s': time.monotonic() - wall,
        'scenarios': scenarios,
    }
    print(json.dumps(_finite(summary), allow_nan=False))
    return 0


if __name__ == '__main__':
    sys.exit(main())
