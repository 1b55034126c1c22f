"""Adaptive NDI rate loop (Eqs 16-17, 25-36) and the PID baseline."""

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.pid_rate_control import PidRateConfig, PidRateController
from quadftc_ros.core.rate_control import (
    AdaptiveNdiConfig,
    AdaptiveNdiRateController,
    make_rate_controller,
    nominal_rate_drift,
    reference_model_step,
    reference_settling_steps,
    spr_margin,
)
from quadftc_ros.core.types import RateSetpoint

NOMINAL = load_airframe(section='nominal')
INERTIA = np.array(NOMINAL.inertia)
TS = 0.01


def _nominal_plant(x, torque, disturbance=0.0):
    """Eq 16 on the nominal model (explicit Euler), plus an additive per-step disturbance."""
    return x + TS * nominal_rate_drift(NOMINAL, x) + TS * torque / INERTIA + disturbance


SECOND_ORDER = {'reference_model': ('second_order', 'second_order', 'first_order'),
                'reference_time_constant': np.array([0.08, 0.08, 0.15])}


def _unlimited(**settings):
    """Shipped gains without torque or Delta bounds; ``settings`` override config fields."""
    return AdaptiveNdiConfig(torque_limit=np.array([1e6, 1e6, 1e6]), delta_limit=1e6,
                             **settings)


def test_ndi_cancels_the_nominal_dynamics_exactly():
    ctl = AdaptiveNdiRateController(_unlimited(), NOMINAL)
    x = np.array([2.0, -1.5, 3.0])          # large rates: strong gyroscopic coupling in f(x)
    rng = np.random.default_rng(1)
    for k in range(200):
        sp = RateSetpoint(t=k * TS, body_rates=rng.uniform(-2, 2, 3), thrust=15.0)
        wrench = ctl.update(k * TS, x, sp)
        x = _nominal_plant(x, wrench.torque)
        # x(k+1) = v(k) + Delta with Delta = 0: the estimated inversion error stays zero.
        np.testing.assert_allclose(ctl.delta_hat, 0.0, atol=1e-12)


def test_tracks_the_reference_model_exactly_on_the_nominal_model():
    cfg = _unlimited()
    ctl = AdaptiveNdiRateController(cfg, NOMINAL)
    x = np.zeros(3)
    sp = RateSetpoint(t=0.0, body_rates=np.array([1.0, -0.5, 0.3]), thrust=15.0)
    for k in range(100):
        ctl.update(k * TS, x, sp)
        x_m_next = ctl.reference
        x = _nominal_plant(x, ctl._last_torque)
        np.testing.assert_allclose(x, x_m_next, atol=1e-12)


def test_adaptive_law_drives_a_constant_disturbance_to_zero_within_settling_time():
    cfg = _unlimited()
    ctl = AdaptiveNdiRateController(cfg, NOMINAL)
    disturbance = np.array([0.05, -0.08, 0.02])   # [rad/s per step] = 5, 8, 2 rad/s^2
    x = np.zeros(3)
    sp = RateSetpoint(t=0.0, body_rates=np.zeros(3), thrust=15.0)
    errors = []
    for k in range(120):
        ctl.update(k * TS, x, sp)
        x = _nominal_plant(x, ctl._last_torque, disturbance)
        errors.append(x - ctl.reference)
    errors = np.abs(np.array(errors))
    # The reference model's own 2 % settling time (first order: about 4 tau_m, 40 samples
    # for tau_m = 0.1 s, 59 for yaw's 0.15 s; the second-order option: 44 at 0.08 s).
    settle = [reference_settling_steps(model, np.exp(-TS / tau))
              for model, tau in zip(cfg.reference_model, cfg.reference_time_constant,
                                    strict=True)]
    for axis in range(3):
        assert errors[settle[axis], axis] < 0.02 * abs(disturbance[axis])
    np.testing.assert_allclose(errors[-1], 0.0, atol=1e-4 * np.abs(disturbance).max())
    np.testing.assert_allclose(ctl.delta_hat, disturbance, rtol=1e-9)


def test_configured_error_transfer_function_is_strictly_positive_real():
    raw = load_node_parameters('rate_controller')
    cfg = AdaptiveNdiConfig.from_dict(raw)
    c1, c2 = cfg.c2
    w = np.linspace(0.0, np.pi, 4001)
    z_inv = np.exp(-1j * w)
    g = 1.0 / (1.0 + c1 * z_inv + c2 * z_inv**2)            # Eq 39
    assert np.all(np.abs(np.roots([1.0, c1, c2])) < 1.0)     # C2 stable
    assert np.min(g.real) > 0.0                              # strictly positive real
    assert spr_margin(cfg.c2) > 0.05


def test_non_spr_design_polynomial_is_rejected():
    with pytest.raises(ValueError, match='positive real'):
        AdaptiveNdiConfig(c2_poles=(0.85, 0.85)).validate()


def test_bad_input_raises_and_leaves_state_unchanged():
    ctl = AdaptiveNdiRateController(None, NOMINAL)
    sp = RateSetpoint(t=0.0, body_rates=np.zeros(3), thrust=15.0)
    ctl.update(0.0, np.array([0.1, 0.0, 0.0]), sp)
    before = (ctl.reference, ctl.delta_hat)
    with pytest.raises(ValueError):
        ctl.update(0.01, np.array([np.nan, 0.0, 0.0]), sp)
    np.testing.assert_array_equal(ctl.reference, before[0])
    np.testing.assert_array_equal(ctl.delta_hat, before[1])


def test_pid_integrator_is_bounded_under_saturation():
    cfg = PidRateConfig(torque_limit=np.array([0.01, 0.01, 0.01]))
    ctl = PidRateController(cfg, NOMINAL)
    sp = RateSetpoint(t=0.0, body_rates=np.array([3.0, -3.0, 1.0]), thrust=15.0)
    for k in range(1000):                   # 10 s of a demand the output cannot meet
        wrench = ctl.update(k * TS, np.zeros(3), sp)
    assert np.all(np.abs(wrench.torque) <= 0.01 + 1e-12)
    assert np.all(np.abs(ctl.integral) <= cfg.integrator_limit + 1e-12)
    # The integrator stopped at the moment of saturation instead of winding up to the bound.
    assert np.all(np.abs(ctl.integral) < 0.05)


def test_rate_controllers_are_selectable_by_name():
    raw = load_node_parameters('rate_controller')
    assert isinstance(make_rate_controller('pid', raw, NOMINAL), PidRateController)
    assert isinstance(make_rate_controller('adaptive_ndi', raw, NOMINAL),
                      AdaptiveNdiRateController)
    with pytest.raises(ValueError):
        make_rate_controller('lqr', raw, NOMINAL)


def _lagged_plant(x, torque_cmd, torque_act, substeps: int = 20):
    """Rigid body (Euler coupling) behind the first-order rotor lag of the airframe."""
    h = TS / substeps
    for _ in range(substeps):
        torque_act = torque_act + h * NOMINAL.motor_bandwidth * (torque_cmd - torque_act)
        x = x + h * (nominal_rate_drift(NOMINAL, x) + torque_act / INERTIA)
    return x, torque_act


def _spinning_run(yaw_enabled: bool, spin: float = 15.0, steps: int = 400, **settings):
    """Spinning at ``spin`` [rad/s] behind the rotor lag; command a world-fixed tilt rate."""
    ctl = AdaptiveNdiRateController(_unlimited(**settings), NOMINAL)
    x = np.array([0.0, 0.0, spin])
    torque_act = np.zeros(3)
    command_world = np.array([0.3, -0.2])
    errors = []
    for k in range(steps):
        yaw = spin * k * TS
        c, s = np.cos(-yaw), np.sin(-yaw)               # world -> body(k) about z
        cmd = np.array([c * command_world[0] - s * command_world[1],
                        s * command_world[0] + c * command_world[1], spin])
        errors.append(np.linalg.norm(x[:2] - cmd[:2]) / np.linalg.norm(command_world))
        sp = RateSetpoint(t=k * TS, body_rates=cmd, thrust=15.0, yaw_enabled=yaw_enabled)
        wrench = ctl.update(k * TS, x, sp)
        x, torque_act = _lagged_plant(x, wrench.torque, torque_act)
        x[2] = spin                                     # the spin is not what is tested
    return np.array(errors)


@pytest.mark.parametrize('settings', [{}, SECOND_ORDER], ids=['first_order', 'second_order'])
def test_yaw_given_up_tracks_a_world_fixed_tilt_rate_while_spinning(settings):
    settled = slice(100, None)                          # after 10 tau_m, for 3 s
    spinning_frame = _spinning_run(yaw_enabled=False, **settings)[settled]
    body_frame = _spinning_run(yaw_enabled=True, **settings)[settled]
    # A body-frame first-order model lags a command turning at 15 rad/s by atan(1.5):
    # |1 - 1/(1 - 1.5j)| = 0.83 of the command; the non-rotating reference model does not
    # (with the second-order option its whole history, x_m(k-1) and r(k-1), is carried too).
    assert body_frame.max() > 0.5
    assert spinning_frame.max() < 0.05
    # ... and stays stable (no slow divergence) up to the spin of a 100 % loss.
    assert _spinning_run(yaw_enabled=False, spin=25.0, **settings)[settled].max() < 0.15


@pytest.mark.parametrize(('config_class', 'key'), [
    (AdaptiveNdiConfig, 'ndi_delta_limit'), (AdaptiveNdiConfig, 'yaw_damping_time_constant'),
    (PidRateConfig, 'pid_derivative_cutoff_hz'), (PidRateConfig, 'yaw_damping_time_constant')])
def test_a_nan_setting_is_rejected(config_class, key):
    # NaN passes any "<= 0" check; it must not reach the loop (it would make every torque NaN).
    raw = load_node_parameters('rate_controller')
    raw[key] = float('nan')
    with pytest.raises(ValueError):
        config_class.from_dict(raw)


def test_the_core_defaults_are_the_shipped_gains():
    # An AdaptiveNdiRateController built without a config flies what the node flies.
    shipped = AdaptiveNdiConfig.from_dict(load_node_parameters('rate_controller'))
    default = AdaptiveNdiConfig()
    np.testing.assert_array_equal(default.reference_time_constant,
                                  shipped.reference_time_constant)
    assert (default.reference_model, default.c2_poles, default.delta_filter, default.k_m) == (
        shipped.reference_model, shipped.c2_poles, shipped.delta_filter, shipped.k_m)


def _model_response(model, tau, command):
    a = np.exp(-TS / tau)
    x_m = x_m_prev = r_prev = 0.0
    out = []
    for r in command:
        x_m, x_m_prev = reference_model_step(model, a, x_m, x_m_prev, r, r_prev), x_m
        r_prev = r
        out.append(x_m)
    return np.array(out)


def test_second_order_reference_model_follows_a_ramp_without_lag():
    # A ramping rate command (what a trajectory's turn-in asks of the rate loop). x_m(k+1)
    # is what the rate reaches at k+1, so it is compared with the command at k+1: the
    # first-order model settles 1 / (1 - a) samples (tau_m + Ts / 2) behind it, the second
    # order one on it (it also makes up the sample of Eq 29's z^-1).
    k = np.arange(301)
    ramp = 0.5 * k * TS                                   # 0.5 rad/s^2
    first = _model_response('first_order', 0.08, ramp[:-1])
    second = _model_response('second_order', 0.08, ramp[:-1])
    first_lag = (ramp[-1] - first[-1]) / 0.5               # [s]
    second_lag = (ramp[-1] - second[-1]) / 0.5
    assert first_lag == pytest.approx(TS / (1.0 - np.exp(-TS / 0.08)), abs=1e-6)
    assert first_lag == pytest.approx(0.08 + 0.5 * TS, abs=2e-4)
    assert abs(second_lag) < 1e-6


def test_second_order_reference_model_step_has_unit_gain_and_bounded_overshoot():
    step = _model_response('second_order', 0.08, np.ones(300))
    # (1 + 2 tau s) / (1 + tau s)^2 overshoots by e^-2 = 13.5 % at 2 tau; the discrete
    # model, which also makes up the one-sample delay, by 15 %, also at 2 tau: step[i] is
    # x_m(i + 1), and x_m(16) is the peak.
    assert step.max() == pytest.approx(1.153, abs=0.005)
    assert np.argmax(step) + 1 == 2 * 8
    assert step[-1] == pytest.approx(1.0, abs=1e-9)
    assert reference_settling_steps('second_order', np.exp(-TS / 0.08)) == 44
    assert reference_settling_steps('first_order', np.exp(-TS / 0.1)) == 40    # 4 tau_m


def test_second_order_reference_model_tracks_a_ramp_on_the_nominal_plant():
    # The closed rate loop follows the model exactly (test above), so it follows the ramp:
    # with the first-order model it would lag 0.085 s (0.04 rad/s at 0.5 rad/s^2).
    ctl = AdaptiveNdiRateController(_unlimited(**SECOND_ORDER), NOMINAL)
    x = np.zeros(3)
    slope = np.array([0.5, -0.5, 0.0])                    # [rad/s^2]
    for k in range(300):
        ctl.update(k * TS, x, RateSetpoint(t=k * TS, body_rates=slope * k * TS, thrust=15.0))
        x = _nominal_plant(x, ctl._last_torque)
    np.testing.assert_allclose(x[:2], slope[:2] * 300 * TS, atol=1e-6)


@pytest.mark.parametrize('models', [['second_order', 'first_order'],
                                    ['second_order', 'second_order', 'third_order'],
                                    'second_order', 2.0])
def test_a_bad_reference_model_is_rejected(models):
    raw = load_node_parameters('rate_controller')
    raw['ndi_reference_model'] = models
    with pytest.raises(ValueError, match='reference_model'):
        AdaptiveNdiConfig.from_dict(raw)


@pytest.mark.parametrize('settings', [{}, SECOND_ORDER], ids=['first_order', 'second_order'])
def test_the_reference_model_starts_at_rest_at_the_measured_rates(settings):
    # No jump at engagement or after reset(): with r = x(0) the model stays at x(0), and on
    # the nominal plant the rates do not move.
    x0 = np.array([0.5, -0.3, 0.2])
    ctl = AdaptiveNdiRateController(_unlimited(**settings), NOMINAL)
    for _ in range(2):
        x = x0.copy()
        for k in range(20):
            ctl.update(k * TS, x, RateSetpoint(t=k * TS, body_rates=x0, thrust=15.0))
            np.testing.assert_allclose(ctl.reference, x0, atol=1e-12)
            x = _nominal_plant(x, ctl._last_torque)
        np.testing.assert_allclose(x, x0, atol=1e-9)
        ctl.reset()


def test_an_unknown_reference_model_name_raises():
    with pytest.raises(ValueError, match='third_order'):
        reference_model_step('third_order', 0.9, 0.0, 0.0, 1.0, 0.0)
