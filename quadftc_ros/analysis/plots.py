"""PNG figures of one or more runs (overlaid), analogues of the paper's Figs 7, 9, 10, 11.

Every figure marks the fault instant with a vertical line; runs are overlaid with their
bag names in the legend, so two runs (e.g. with and without FDI, adaptive vs PID) compare
directly.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use('Agg')  # files only: no display needed (and none on a CI machine)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadftc_ros.analysis.metrics import fault_truth  # noqa: E402
from quadftc_ros.analysis.series import Run  # noqa: E402

__all__ = ['FIGURES', 'plot_runs']

#: File names written by `plot_runs`, with what each shows.
FIGURES = {
    'trajectory_3d.png': '3-D trajectory, truth vs setpoint (Fig. 9a/10a)',
    'position_euler.png': 'position and Euler angles vs time (Figs 7, 9, 10)',
    'controller_outputs.png': 'controller outputs u_z, u_phi, u_theta, u_psi (Fig. 9)',
    'motor_speeds.png': 'rotor speeds, commanded and true (Fig. 9)',
    'rate_jump.png': 'body-rate variation around the fault instant (Table 2, Figs 9-10)',
    'fault_estimate.png': 'FDI estimated loss per motor vs the applied truth (Fig. 9)',
}
_COLORS = plt.rcParams['axes.prop_cycle'].by_key()['color']


def _fault_lines(axes, runs: list[Run]) -> None:
    for i, run in enumerate(runs):
        t_f = fault_truth(run).t
        if math.isfinite(t_f):
            for ax in np.atleast_1d(axes).ravel():
                ax.axvline(t_f, color=_COLORS[i % len(_COLORS)], linestyle=':', linewidth=1)


def _title(runs: list[Run]) -> str:
    parts = []
    for run in runs:
        truth = fault_truth(run)
        fault = (f'{truth.loss:.0%} loss on motor {truth.motor} at {truth.t:.2f} s'
                 if math.isfinite(truth.t) else 'no fault')
        parts.append(f'{run.label}: {fault}')
    return '\n'.join(parts)


def _trajectory(runs: list[Run], path: Path) -> None:
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection='3d')
    for i, run in enumerate(runs):
        color = _COLORS[i % len(_COLORS)]
        p = run.position.values
        if len(p):
            ax.plot(p[:, 0], p[:, 1], p[:, 2], color=color, label=f'{run.label} truth')
        if len(run.setpoint):
            s = run.setpoint.values
            ax.plot(s[:, 0], s[:, 1], s[:, 2], color=color, linestyle='--', linewidth=1,
                    label=f'{run.label} setpoint')
        t_f = fault_truth(run).t
        if math.isfinite(t_f) and len(p):
            k = min(np.searchsorted(run.position.t, t_f), len(p) - 1)
            ax.scatter(*p[k], color=color, marker='x', s=60, label=f'{run.label} fault')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    ax.set_title('3-D trajectory (map, ENU)\n' + _title(runs), fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _grid(runs: list[Run], path: Path, title: str, panels) -> None:
    """panels: list of (ylabel, [(run -> (t, y) or None, style, name), ...])."""
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.0 * len(panels) + 0.8),
                             sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (ylabel, curves) in zip(axes, panels, strict=True):
        for i, run in enumerate(runs):
            color = _COLORS[i % len(_COLORS)]
            for get, style, name in curves:
                data = get(run)
                if data is not None and len(data[0]):
                    ax.plot(data[0], data[1], style, color=color, linewidth=1,
                            label=f'{run.label} {name}'.strip())
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7, loc='best')
    _fault_lines(axes, runs)
    axes[-1].set_xlabel('sim time [s]')
    fig.suptitle(title + '\n' + _title(runs), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _col(name: str, index: int, scale: float = 1.0):
    def get(run: Run):
        series = getattr(run, name)
        return (series.t, series.values[:, index] * scale) if len(series) else None
    return get


def plot_runs(runs: list[Run], out_dir: str | Path, *, zoom_s: float = 0.3) -> list[Path]:
    """Write every figure of `FIGURES` for ``runs`` into ``out_dir``; return the paths.

    Args:
        runs: one or more runs, overlaid.
        out_dir: created if missing.
        zoom_s: half-width of the rate-jump window around the fault [s].

    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    deg = 180.0 / math.pi
    paths = {name: out / name for name in FIGURES}
    _trajectory(runs, paths['trajectory_3d.png'])
    _grid(runs, paths['position_euler.png'], 'Position [m, map] and Euler angles [deg]', [
        (f'{axis} [m]', [(_col('position', i), '-', ''), (_col('setpoint', i), '--', 'sp')])
        for i, axis in enumerate('xyz')] + [
        (f'{name} [deg]', [(_col('euler', i, deg), '-', '')] + (
            [(_col('setpoint', 3, deg), '--', 'sp')] if i == 2 else []))
        for i, name in enumerate(('roll', 'pitch', 'yaw'))])
    _grid(runs, paths['controller_outputs.png'], 'Controller outputs (Eq 7 generalised inputs)',
          [(label, [(_col('wrench', i), '-', '')]) for i, label in enumerate(
              ('u_z [N]', 'u_phi [N m]', 'u_theta [N m]', 'u_psi [N m]'))])
    _grid(runs, paths['motor_speeds.png'], 'Rotor speeds [rad/s]', [
        (f'motor {i + 1}', [(_col('motor_speeds', i), '-', 'true'),
                            (_col('motor_commands', i), '--', 'cmd')]) for i in range(4)])
    _rate_jump(runs, paths['rate_jump.png'], zoom_s)
    _grid(runs, paths['fault_estimate.png'], 'Fault estimate: loss fraction per motor', [
        (f'motor {i + 1}', [(_col('estimated_loss', i), '-', 'FDI estimate'),
                            (_col('applied_loss', i), '--', 'applied (truth)')])
        for i in range(4)])
    return list(paths.values())


def _rate_jump(runs: list[Run], path: Path, zoom_s: float) -> None:
    deg = 180.0 / math.pi
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for i, run in enumerate(runs):
        color = _COLORS[i % len(_COLORS)]
        t_f = fault_truth(run).t
        if not math.isfinite(t_f):
            continue
        truth = run.body_rates.window(t_f - zoom_s, t_f + zoom_s)
        ekf = run.ekf_rates.window(t_f - zoom_s, t_f + zoom_s)
        for j, ax in enumerate(axes):
            if len(truth):
                ax.plot(truth.t - t_f, truth.values[:, j] * deg, '.-', color=color,
                        linewidth=1, label=f'{run.label} truth')
            if len(ekf):
                ax.plot(ekf.t - t_f, ekf.values[:, j] * deg, 'x--', color=color,
                        linewidth=0.8, label=f'{run.label} EKF')
    for ax, name in zip(axes, ('p', 'q', 'r'), strict=True):
        ax.axvline(0.0, color='k', linestyle=':', linewidth=1)
        ax.set_ylabel(f'{name} [deg/s]')
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
    axes[-1].set_xlabel('time from fault [s] (samples every Ts)')
    fig.suptitle('Angular-rate variation at the fault (body FLU)\n' + _title(runs), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
