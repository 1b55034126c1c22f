"""Realtime under load: a CPU burner on both cores, no false alarm, the real fault handled.

Issue 15: on a busy machine the realtime graph once declared a healthy rotor lost and ended
as "completed". Here ``quadftc run hover_fault --mode realtime`` runs while two busy loops
compete for both cores: the scheduled fault (40 % on motor 2 at 5 s) must be detected on
motor 2 and recovered from, no other motor may be reported, no FAILSAFE, and the runner's
end summary must say whatever went wrong (deadline misses included).
"""

from __future__ import annotations

import json
import subprocess
import sys

from quadftc_ros.runner.graph import run_scenario
from quadftc_ros.runner.scenario import load_scenario

BUSY_LOOP = 'import time\nend = time.monotonic() + 300\nwhile time.monotonic() < end: pass\n'


def test_realtime_with_both_cores_busy_detects_the_real_fault_and_no_other(tmp_path):
    scenario = load_scenario('hover_fault')
    scenario.mode = 'realtime'
    scenario.duration_s = 10.0
    burners = [subprocess.Popen([sys.executable, '-c', BUSY_LOOP]) for _ in range(2)]
    try:
        result = run_scenario(scenario, bag=tmp_path / 'rt.mcap', quiet=True,
                              log_dir=tmp_path / 'logs')
    finally:
        for burner in burners:
            burner.kill()
            burner.wait()
    assert result.crashed is None, result.reason
    detections = [m for m in result.modes if m.startswith('FAULT_DETECTED')]
    assert detections and all('motor 2 ' in m for m in detections), result.modes
    assert any(m.startswith(('RECONFIGURED', 'LANDED')) for m in result.modes), result.modes
    assert not any(p.startswith(('false alarm', 'FAILSAFE')) for p in result.problems), \
        result.problems
    # Honest summary: deadline misses on /sim/status are named in the end reason.
    status = json.loads((tmp_path / 'logs' / 'sim_status.json').read_text())
    missed = any('[timing: ' in m for m in result.modes)
    assert missed == any(p.startswith('deadline misses') for p in result.problems)
    assert (result.exit_code == 0) == (result.reason == 'completed') == (not result.problems)
    assert status['mode'] == 'realtime' and status['t'] >= 9.0
