"""Run metrics: tracking, attitude, altitude, fault detection and identification, landing.

Pure numpy on a `series.Run`. Definitions (docs/recording.md repeats them):

- fault truth: the sim's scheduled faults (``fault_times/motors/losses`` parameters seen in
  /parameter_events, exact), else the /sim/status bracket (last status without, first with
  a loss, 10 Hz) refined to the step where the true body rates change slope (a live
  injection through the parameter service takes effect at the next physics step), else
  the log time of the first motor_loss parameter change; motor = the one with the largest
  loss;
- tracking RMSE [m]: 3-D distance between the true position and the setpoint of the same
  stamp, over ``window`` seconds before the fault and after it (the after-window ends
  early when the supervisor starts an emergency landing);
- attitude excursion [deg]: largest |roll| or |pitch| change from its mean over the second
  before the fault, within the after-window; yaw error: largest |psi - psi_setpoint|;
- altitude loss [m]: z at the fault minus the lowest z in the after-window;
- flight after the fault, from the fault to the touchdown (or the end), not cut at the
  landing decision (a large loss lands at once, and its flight is what matters): max tilt
  [deg] of body z from the vertical, max |r| [rad/s] (a vehicle that gave up yaw spins),
  max sink below the setpoint [m] (z_sp - z) and max horizontal distance from the setpoint
  [m] (drift);
- rate jump [deg/s]: the one-sample change of the true body rates (p, q, r) across the
  fault step, the quantity of the paper's Table 2 and Figs 9-10;
- detection delay: FDI ``detected_at`` of the identified motor minus the fault time [s]
  and in steps of Ts; identified loss: its latest estimated loss;
- landing error [m]: horizontal distance from touchdown to the last setpoint; touchdown
  speed [m/s] and tilt [deg] as the sim measured them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadftc_ros.analysis.series import Run, Series

__all__ = ['FaultTruth', 'compute_metrics', 'fault_truth']

NAN = float('nan')
LANDING_MODES = ('EMERGENCY_LANDING', 'LANDING', 'LANDED')


class FaultTruth(NamedTuple):
    """The first injected fault: t [s] (NaN when none), motor 1..4 (0), loss in [0, 1]."""

    t: float
    motor: int
    loss: float


def fault_truth(run: Run) -> FaultTruth:
    """The first injected fault of a run (see the module doc for the sources' priority)."""
    schedule = {name: value for _, node, name, value in run.fault_parameters
                if node.endswith('sim') and name in ('fault_times', 'fault_motors',
                                                     'fault_losses')}
    if {'fault_times', 'fault_motors', 'fault_losses'} <= set(schedule):
        entries = sorted((float(t), int(m), float(f)) for t, m, f in zip(
            schedule['fault_times'], schedule['fault_motors'], schedule['fault_losses'],
            strict=False) if float(t) >= 0.0 and float(f) > 0.0)
        if entries:
            return FaultTruth(*entries[0])
    applied = run.applied_loss
    hits = np.flatnonzero(np.any(applied.values > 0.0, axis=1)) if len(applied) else []
    if len(hits):
        first = hits[0]
        losses = applied.values[first]
        t_after = float(applied.t[first])
        t_before = float(applied.t[first - 1]) if first > 0 else -math.inf
        return FaultTruth(_refine_fault_time(run, t_before, t_after),
                          int(np.argmax(losses)) + 1, float(losses.max()))
    for t, node, name, value in sorted(run.fault_parameters, key=lambda e: e[0]):
        if node.endswith('sim') and name == 'motor_loss' and value is not None:
            losses = np.asarray(value, dtype=float)
            if losses.shape == (4,) and np.any(losses > 0.0):
                return FaultTruth(t, int(np.argmax(losses)) + 1, float(losses.max()))
    return FaultTruth(NAN, 0, 0.0)


def _refine_fault_time(run: Run, t_before: float, t_after: float) -> float:
    """Fault time from the /sim/status bracket (t_before: last without a loss, t_after: first).

    /sim/status goes out at 10 Hz and at once when the loss changes.
    A thrust loss acts at once (no motor lag), so the true body rates change slope at the
    fault: the fault acted during the step that ends at the sample k with the largest
    one-sample change of angular acceleration, i.e. t_f = t_(k-1). That sample k may be one
    step after t_after: a scheduled loss is announced with the first output it shaped, but a
    live one (the parameter service) with the step at which it was set, before the step it
    acts in. Without truth rates the bracket's end is returned.
    """
    rates = run.body_rates
    if len(rates) < 4:
        return t_after
    accel = np.diff(rates.values, axis=0)              # rate change over each step
    jerk = np.linalg.norm(np.diff(accel, axis=0), axis=1)  # change of that change
    t_end = rates.t[2:]                                 # sample that ends the 2nd step
    inside = (t_end > t_before) & (t_end <= t_after + _step(run) + 1e-9)
    if not np.any(inside):
        return t_after
    k = int(np.flatnonzero(inside)[np.argmax(jerk[inside])])
    return float(rates.t[k + 1])  # start of the step whose end sample shows the jump


def _step(run: Run) -> float:
    dt = np.diff(run.position.t)
    return float(np.median(dt)) if len(dt) else 0.01


def _landing_start(run: Run) -> float:
    for t, text in run.modes:
        if text.split(':', 1)[0].strip() in LANDING_MODES:
            return t
    return math.inf


def _at_stamps(series: Series, t: np.ndarray) -> np.ndarray:
    """Values of a step-wise signal at times t (the latest sample at or before each t)."""
    index = np.searchsorted(series.t, t + 1e-9, side='right') - 1
    out = np.full((len(t), series.values.shape[1]), np.nan)
    ok = index >= 0
    out[ok] = series.values[index[ok]]
    return out


def _rmse(run: Run, start: float, end: float) -> float:
    truth = run.position.window(start, end)
    if not len(truth) or not len(run.setpoint):
        return NAN
    setpoint = _at_stamps(run.setpoint, truth.t)[:, :3]
    error = np.linalg.norm(truth.values - setpoint, axis=1)
    error = error[np.isfinite(error)]
    return float(np.sqrt(np.mean(error ** 2))) if len(error) else NAN


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def compute_metrics(run: Run, *, window_s: float = 10.0) -> dict[str, object]:
    """All metrics of one run as a flat, JSON-friendly dict (NaN where not applicable).

    Args:
        run: the decoded run.
        window_s: length of the before/after-fault windows [s].

    """
    truth = fault_truth(run)
    ts = _step(run)
    t0 = float(run.setpoint.t[0]) if len(run.setpoint) else (
        float(run.position.t[0]) if len(run.position) else 0.0)
    t_end = float(run.position.t[-1]) + ts if len(run.position) else 0.0
    landing = _landing_start(run)
    has_fault = math.isfinite(truth.t)
    t_f = truth.t if has_fault else t_end
    after_end = min(t_f + window_s, landing if landing > t_f else t_f + window_s, t_end)
    out: dict[str, object] = {
        'bag': str(run.path), 'complete_bag': run.complete,
        'duration_s': round(t_end - (float(run.position.t[0]) if len(run.position) else 0), 3),
        'fault_t_s': truth.t, 'fault_motor': truth.motor, 'fault_loss': truth.loss,
        'rmse_before_m': _rmse(run, max(t0, t_f - window_s), t_f),
        'rmse_after_m': _rmse(run, t_f, after_end) if has_fault else NAN,
    }
    pre = run.euler.window(t_f - 1.0, t_f)
    post = run.euler.window(t_f, after_end)
    if has_fault and len(pre) and len(post):
        base = pre.values.mean(axis=0)
        excursion = np.abs(post.values[:, :2] - base[:2])
        out['attitude_excursion_deg'] = float(np.degrees(excursion.max()))
        out['max_roll_deg'] = float(np.degrees(np.abs(post.values[:, 0]).max()))
        out['max_pitch_deg'] = float(np.degrees(np.abs(post.values[:, 1]).max()))
    else:
        out.update(attitude_excursion_deg=NAN, max_roll_deg=NAN, max_pitch_deg=NAN)
    if has_fault and len(post) and len(run.setpoint):
        yaw_sp = _at_stamps(run.setpoint, post.t)[:, 3]
        yaw_err = np.abs(_wrap(post.values[:, 2] - yaw_sp))
        out['max_yaw_error_deg'] = float(np.degrees(np.nanmax(yaw_err)))
    else:
        out['max_yaw_error_deg'] = NAN
    z = run.position.window(t_f, after_end)
    out['altitude_loss_m'] = (float(z.values[0, 2] - z.values[:, 2].min())
                              if has_fault and len(z) else NAN)
    out['rate_jump_dps'] = _rate_jump(run.body_rates, t_f) if has_fault else [NAN] * 3
    out.update(_flight_after_fault(run, t_f, t_end) if has_fault else {
        key: NAN for key in FLIGHT_KEYS})
    out.update(_identification(run, truth, ts))
    out.update(_landing(run))
    out['lockstep_timeouts'] = run.timeouts
    out['sim_steps'] = run.sim_step
    out['modes'] = _mode_changes(run)
    return out


FLIGHT_KEYS = ('max_tilt_after_fault_deg', 'max_spin_rate_radps', 'max_sink_below_setpoint_m',
               'max_horizontal_error_m')


def _flight_after_fault(run: Run, t_f: float, t_end: float) -> dict[str, float]:
    """Tilt, spin, sink and drift from the fault to the touchdown (or the end)."""
    touchdown = run.touchdown['t'] if run.touchdown is not None else math.nan
    end = touchdown if math.isfinite(touchdown) and touchdown > t_f else t_end
    out = dict.fromkeys(FLIGHT_KEYS, NAN)
    euler = run.euler.window(t_f, end)
    if len(euler):
        roll, pitch = euler.values[:, 0], euler.values[:, 1]
        tilt = np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1.0, 1.0))
        out['max_tilt_after_fault_deg'] = float(np.degrees(tilt.max()))
    rates = run.body_rates.window(t_f, end)
    if len(rates):
        out['max_spin_rate_radps'] = float(np.abs(rates.values[:, 2]).max())
    truth = run.position.window(t_f, end)
    if len(truth) and len(run.setpoint):
        setpoint = _at_stamps(run.setpoint, truth.t)[:, :3]
        sink = setpoint[:, 2] - truth.values[:, 2]
        drift = np.hypot(*(truth.values[:, :2] - setpoint[:, :2]).T)
        if np.any(np.isfinite(sink)):
            out['max_sink_below_setpoint_m'] = float(max(np.nanmax(sink), 0.0))
            out['max_horizontal_error_m'] = float(np.nanmax(drift))
    return out


def _rate_jump(rates: Series, t_f: float) -> list[float]:
    before = np.searchsorted(rates.t, t_f + 1e-9, side='right') - 1
    if before < 0 or before + 1 >= len(rates):
        return [NAN] * 3
    jump = rates.values[before + 1] - rates.values[before]
    return [float(v) for v in np.degrees(jump)]


def _identification(run: Run, truth: FaultTruth, ts: float) -> dict[str, object]:
    detected = np.asarray(run.detected_at, dtype=float)
    out: dict[str, object] = {'identified_motor': 0, 'identified_loss': NAN,
                              'detected_at_s': NAN, 'detection_delay_s': NAN,
                              'detection_delay_steps': NAN, 'identified_correctly': False,
                              'loss_error': NAN}
    if not np.any(np.isfinite(detected)):
        return out
    motor = int(np.nanargmin(detected))
    out['identified_motor'] = motor + 1
    out['detected_at_s'] = float(detected[motor])
    if len(run.estimated_loss):
        out['identified_loss'] = float(run.estimated_loss.values[-1, motor])
    if math.isfinite(truth.t):
        delay = float(detected[motor]) - truth.t
        out['detection_delay_s'] = delay
        out['detection_delay_steps'] = int(round(delay / ts))
        out['identified_correctly'] = motor + 1 == truth.motor
        out['loss_error'] = float(out['identified_loss']) - truth.loss
    return out


def _landing(run: Run) -> dict[str, object]:
    out: dict[str, object] = {'touchdown_t_s': NAN, 'touchdown_speed_mps': NAN,
                              'touchdown_tilt_deg': NAN, 'landing_error_m': NAN}
    if run.touchdown is None:
        return out
    t = run.touchdown['t']
    out['touchdown_t_s'] = t
    out['touchdown_speed_mps'] = abs(run.touchdown['speed'])
    out['touchdown_tilt_deg'] = math.degrees(run.touchdown['tilt'])
    if len(run.position) and len(run.setpoint) and math.isfinite(t):
        where = _at_stamps(run.position, np.array([t]))[0]
        target = run.setpoint.values[-1]
        out['landing_error_m'] = float(np.hypot(where[0] - target[0], where[1] - target[1]))
    return out


def _mode_changes(run: Run) -> list[list[object]]:
    changes: list[list[object]] = []
    for t, text in run.modes:
        mode = text.split(':', 1)[0].strip()
        if not changes or changes[-1][1] != mode:
            changes.append([round(t, 3), mode])
    return changes
