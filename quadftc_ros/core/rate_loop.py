"""One inner-loop sample: yaw policy, three-rotor or rate law, fault-aware mixer (Eq 8/47).

The composition the rate_controller node, the headless closed loop and the real-time loop
share, so that they cannot differ: the laws themselves live in core/rate_control.py,
core/pid_rate_control.py and core/complete_loss.py, the allocation in core/mixer.py.
"""

from __future__ import annotations

import numpy as np

from quadftc_ros.core.complete_loss import ThreeRotorController, three_rotor_wrench
from quadftc_ros.core.mixer import Mixer, with_yaw_policy
from quadftc_ros.core.types import RateSetpoint, Wrench

__all__ = ['rate_loop_and_mix']


def rate_loop_and_mix(t: float, sp: RateSetpoint, euler, body_rates, effectiveness,
                      armed: bool, law, three_rotor: ThreeRotorController,
                      mixer: Mixer) -> tuple[Wrench, np.ndarray]:
    """One inner-loop sample, the same in the rate_controller node and the headless loop.

    Yaw policy for the fault size, then the three-rotor law when a rotor is lost or the rate
    law otherwise, the mixer (Eq 8/47), and both laws told what was commanded/delivered.

    Args:
        t: sim time [s].
        sp: the rate setpoint of this step.
        euler: estimated (roll, pitch, yaw) [rad], ZYX.
        body_rates: estimated [p, q, r] [rad/s, FLU].
        effectiveness: per motor 1 - f_i from the FDI.
        armed: False stops the motors.
        law: AdaptiveNdiRateController or PidRateController.
        three_rotor: the three-rotor law.
        mixer: the fault-aware mixer.

    Returns:
        (demanded wrench, commanded rotor speeds [rad/s]); the delivered wrench is in
        ``mixer.last``.

    """
    sp = with_yaw_policy(sp, mixer, effectiveness)
    wrench = three_rotor_wrench(t, sp, euler, body_rates, effectiveness, three_rotor,
                                mixer.config.complete_loss_effectiveness)
    law_flies = wrench is None
    yaw_enabled = sp.yaw_enabled and law_flies
    if law_flies:
        wrench = law.update(t, body_rates, sp)
    if not armed:
        wrench = Wrench(t=t, thrust=0.0, torque=np.zeros(3))
    speeds = mixer.mix(wrench, effectiveness, yaw_enabled=yaw_enabled)
    if law_flies:
        law.notify_applied(mixer.last.achieved[1:])
    else:
        # Its reference model, error history and Delta estimate would be stale if the rotor
        # came back (/fdi/clear): it then starts again from the measured rates.
        law.reset()
    three_rotor.notify_commanded(speeds, effectiveness)
    return wrench, speeds
