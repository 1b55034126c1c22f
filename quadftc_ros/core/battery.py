"""A flight battery: equivalent circuit (OCV(SOC), series R0, one R1-C1 pair) and its sag.

Thevenin model of a LiPo pack of ``cells`` in series (docs/simulator.md, "Battery"):

    V = OCV(SOC) - V1 - R0 I,    dV1/dt = -V1 / (R1 C1) + I / C1,    dSOC/dt = -I / (3600 Q)

with the current drawn for the rotors' electrical power P = sum_i Q_i Omega_i / eta
(Q_i = (1 - f_i) d Omega_i^2 the drag torque of Eq 6, eta the motor+ESC efficiency):
V I = P, the smaller root of R0 I^2 - (OCV - V1) I + P = 0 (beyond the pack's maximum power
(OCV - V1)^2 / (4 R0) the current of that point). Over a step dt the current is held and the
R1-C1 pair is integrated exactly: V1 <- V1 e^(-dt/tau) + R1 I (1 - e^(-dt/tau)).

What it does to the vehicle: the ESC's reachable speed scales with the voltage (a motor's
no-load speed is kV x V), so the simulator clamps the motor targets to
Omega_max x min(1, V / V_ref), V_ref = ``reference_voltage``: the airframe's Omega_max holds
at V_ref and a sagging pack lowers it, a slow loss of thrust margin that is no rotor fault.

Parameters (S500-like 4S pack, ``BatteryConfig`` defaults): 4S 5000 mAh LiPo (the usual
S500 pack, 3000-5000 mAh); OCV(SOC) per cell: a typical LiPo rest-voltage curve (4.20 V
full, 3.82 V at 50 %, 3.27 V empty, as hobby-pack data sheets tabulate it; not measured on a
pack here); R0 = 30 mOhm for the pack with its wiring (about 5 mOhm per cell of a 25-35 C
pack plus leads and connector), R1 = 15 mOhm, C1 = 2000 F (tau = 30 s, the slow
polarisation of LiPo cells, order of magnitude from equivalent-circuit fits in the
literature, e.g. Chen & Rincon-Mora, IEEE Trans. Energy Conversion 21(2), 2006, for the
model form); eta = 0.75; V_ref = 16.8 V (4 x 4.20 V). At hover the rotors take about 106 W
of shaft power, 141 W electrical, 9 A: 0.4 V of sag under load, and a full pack lasts about
30 min. Off by default (``enabled`` False): the simulator then never scales Omega_max.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ['LIPO_OCV_TABLE', 'BatteryConfig', 'Battery']

#: (state of charge [-], open-circuit voltage per cell [V]) of a LiPo cell at rest.
LIPO_OCV_TABLE = ((0.0, 3.27), (0.05, 3.61), (0.1, 3.69), (0.2, 3.74), (0.3, 3.77),
                  (0.4, 3.79), (0.5, 3.82), (0.6, 3.87), (0.7, 3.93), (0.8, 4.00),
                  (0.9, 4.08), (1.0, 4.20))


@dataclass(frozen=True)
class BatteryConfig:
    """The pack (defaults: an S500-like 4S 5000 mAh LiPo, module docstring).

    Attributes:
        enabled: model the battery at all (False: Omega_max is the airframe's, always).
        cells: cells in series [-]. capacity_ah: Q [A h]. initial_soc: SOC at reset [-].
        r0: series resistance [Ohm]. r1, c1: polarisation pair [Ohm, F].
        efficiency: eta, shaft power over electrical power [-].
        reference_voltage: V_ref, where the airframe's Omega_max holds [V].

    """

    enabled: bool = False
    cells: int = 4
    capacity_ah: float = 5.0
    initial_soc: float = 1.0
    r0: float = 0.030
    r1: float = 0.015
    c1: float = 2000.0
    efficiency: float = 0.75
    reference_voltage: float = 16.8

    def validate(self) -> None:
        """Raise ValueError with the reason on an invalid pack."""
        if not isinstance(self.cells, int) or isinstance(self.cells, bool) or \
                not 1 <= self.cells <= 14:
            raise ValueError(f'battery cells must be an integer in 1..14, got {self.cells}')
        checks = (('capacity_ah', self.capacity_ah, 0.0, 1000.0),
                  ('r0', self.r0, 0.0, 10.0), ('r1', self.r1, 0.0, 10.0),
                  ('c1', self.c1, 0.0, 1e7), ('efficiency', self.efficiency, 0.0, 1.0),
                  ('reference_voltage', self.reference_voltage, 0.0, 100.0))
        for name, value, low, high in checks:
            if not (math.isfinite(value) and low < value <= high):
                raise ValueError(f'battery {name} must be in ({low:g}, {high:g}], got {value}')
        if not (math.isfinite(self.initial_soc) and 0.0 <= self.initial_soc <= 1.0):
            raise ValueError(f'battery initial_soc must be in [0, 1], got {self.initial_soc}')


class Battery:
    """State of one pack: SOC, the R1-C1 voltage, the last current and terminal voltage.

    Attributes:
        soc: state of charge [-]. v1: polarisation voltage [V]. current: [A].
        voltage: terminal voltage [V] at the last current.

    """

    def __init__(self, config: BatteryConfig) -> None:
        """Full (``initial_soc``) and at rest."""
        config.validate()
        self.config = config
        self._soc_points = np.array([s for s, _ in LIPO_OCV_TABLE])
        self._ocv_points = np.array([v for _, v in LIPO_OCV_TABLE]) * config.cells
        self.soc = float(config.initial_soc)
        self.v1 = 0.0
        self.current = 0.0
        self.voltage = self.open_circuit_voltage()

    def open_circuit_voltage(self) -> float:
        """OCV(SOC) of the pack [V] (linear between the table's points)."""
        return float(np.interp(self.soc, self._soc_points, self._ocv_points))

    def step(self, power: float, dt: float) -> float:
        """Draw electrical ``power`` [W] for ``dt`` [s]; returns the terminal voltage [V].

        Raises:
            ValueError: on a negative or non-finite power or step (nothing changes).

        """
        if not (math.isfinite(power) and power >= 0.0 and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'power must be >= 0 W and dt > 0 s, got {power}, {dt}')
        cfg = self.config
        source = self.open_circuit_voltage() - self.v1
        disc = source * source - 4.0 * cfg.r0 * power
        current = (source - math.sqrt(disc)) / (2.0 * cfg.r0) if disc > 0.0 else \
            source / (2.0 * cfg.r0)
        self.current = current
        self.voltage = source - cfg.r0 * current
        decay = math.exp(-dt / (cfg.r1 * cfg.c1))
        self.v1 = self.v1 * decay + cfg.r1 * current * (1.0 - decay)
        self.soc = max(0.0, self.soc - current * dt / (3600.0 * cfg.capacity_ah))
        return self.voltage

    @property
    def speed_scale(self) -> float:
        """min(1, V / V_ref): the fraction of the airframe's Omega_max the ESC can reach."""
        return min(1.0, max(0.0, self.voltage / self.config.reference_voltage))

    def electrical_power(self, drag_coefficient: float, speeds, effectiveness) -> float:
        """Electrical power [W] for rotor speeds [rad/s]: sum (1 - f_i) d Omega_i^3 / eta."""
        shaft = sum(e * drag_coefficient * w * w * w
                    for w, e in zip(speeds, effectiveness, strict=True))
        return shaft / self.config.efficiency
