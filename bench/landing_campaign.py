"""Emergency-landing campaign (issue 5): motors 1-4 x losses 10..50 % x random fault times.

Every run is a mission flight on the headless closed loop (core/closed_loop.py: the graph's
cores with its step pipelining): the simulator with sensor noise, the project's EKF and FDI
(config/ekf.yaml, config/fdi.yaml), the adaptive NDI rate loop, and the AELA supervisor
(config/supervisor.yaml) fed with the downward camera (core/camera.py, 5 Hz, pixel noise)
rendered from the true pose over the world, as the sim node does. A fault is injected at a
random time during the mission; the supervisor must detect, reconfigure, choose a site from
the images and land there.

Per run it measures, from the simulator's truth:
- landed: the simulator recorded a touchdown, the supervisor is LANDED with motors stopped;
- landing error: touchdown point vs the site the supervisor chose [m];
- touchdown vertical speed [m/s] and tilt [deg]: the larger of the simulator's
  TouchdownReport and the logged truth just before the first contact;
- obstacle violations: the touchdown footprint (body radius) overlapping an obstacle, or
  within body radius + 1 m of a person; or any point of the flown path inside an obstacle's
  footprint grown by the body radius while lower than its top + body radius (people: 2 m).
  ``min_touchdown_clearance_m`` / ``min_touchdown_person_clearance_m`` report the margins
  actually left (distance from the touchdown point to the nearest footprint).

    .venv/bin/python bench/landing_campaign.py [--quick] [--seed N] [--worlds a,b]

One line per run, then the summary JSON as the last line.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadftc_ros.core.airframe import default_config_dir, load_airframe
from quadftc_ros.core.camera import CameraConfig, DownwardCamera  # noqa: E402
from quadftc_ros.core.closed_loop import ClosedLoop  # noqa: E402
from quadftc_ros.core.ekf import Estimator, load_ekf_config  # noqa: E402
from quadftc_ros.core.fdi import FaultDetector, load_fdi_config  # noqa: E402
from quadftc_ros.core.landing_site import CameraModel  # noqa: E402
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.simulator import FaultEvent, SimConfig  # noqa: E402
from quadftc_ros.core.supervisor import LANDED, Supervisor, SupervisorConfig  # noqa: E402
from quadftc_ros.core.world import load_world  # noqa: E402

TRUTH = load_airframe(section='truth')
NOMINAL = load_airframe(section='nominal')
#: Mission per world [m, map]: take-off from (0, 0) to the first height, then the legs.
MISSIONS = {
    # The demo's survey track over the park (trees, benches, people along it).
    'park': [0.0, 0.0, 8.0, 12.0, 0.0, 8.0, 12.0, 12.0, 8.0, 0.0, 12.0, 8.0],
    # Over the oak, past the walker and back, high enough for the oak (8 m).
    'open_field': [0.0, 0.0, 9.0, 10.0, 8.0, 9.0, -6.0, 3.0, 9.0, 0.0, 0.0, 9.0],
    # Up the street past the parked cars and people, over house 1 (7 m) and back down the
    # east side: little free ground, small gaps between obstacles (not part of the default
    # worlds: --worlds village).
    'village': [0.0, -7.0, 10.0, 0.0, 10.0, 10.0, 12.0, 10.0, 10.0, 12.0, -2.0, 10.0,
                0.0, -7.0, 10.0],
}
#: Take-off point per world [m, map] (clear ground around it); (0, 0) where not listed.
TAKEOFF = {'village': (0.0, -7.0)}
LOSSES = (0.1, 0.2, 0.3, 0.4, 0.5)
FAULT_WINDOW = (9.0, 32.0)  # [s] after take-off, during the legs
MAX_DURATION = 150.0  # [s] sim
PERSON_STANDOFF = 1.0  # [m] beyond the body radius: a touchdown this close to a person counts
PERSON_PATH_HEIGHT = 2.0  # [m] flying lower than this near a person counts


class CameraSupervisor:
    """The supervisor as the closed loop calls it, with the camera the sim node would send."""

    def __init__(self, supervisor: Supervisor, loop_sim, camera: DownwardCamera) -> None:
        """Wrap ``supervisor``; images are rendered from ``loop_sim``'s true pose."""
        self.sup = supervisor
        self.sim = loop_sim
        self.camera = camera
        fx, fy, cx, cy = camera.config.intrinsics
        self.model = CameraModel(camera.config.width, camera.config.height, fx, fy, cx, cy)
        self.next_frame = 0.0

    @property
    def mode(self) -> str:
        """The supervisor's mode."""
        return self.sup.mode

    def reset(self) -> None:
        """Back to the start."""
        self.sup.reset()
        self.next_frame = 0.0

    def update(self, est, fault):
        """Setpoint for the next step; a frame every camera period (sim time)."""
        image = None
        if est.t >= self.next_frame - 1e-9:
            state = self.sim.state
            image = self.camera.render(state.position, state.quaternion)
            self.next_frame += self.camera.config.period
        return self.sup.update(est, fault, image=image,
                               camera=self.model if image is not None else None)


def last_airborne(log, ground_z: float) -> tuple[float, float]:
    """|vertical speed| [m/s] and tilt [deg] of the truth just before the final first contact.

    The simulator reports the latest contact, which after a hop of a few millimetres (thrust
    still on until touchdown is confirmed) can be a much slower one.
    """
    flying = np.where(log.position[:, 2] > ground_z + 0.05)[0]
    if not flying.size:
        return 0.0, 0.0
    # First row within 1 mm of the ground (at 0.3 m/s a 10 ms step covers 3 mm); the impact
    # is within the two steps before it.
    near = np.where(log.position[flying[-1]:, 2] <= ground_z + 1e-3)[0]
    if not near.size:
        return 0.0, 0.0
    j = flying[-1] + near[0]
    rows = slice(max(j - 2, 0), j + 1)
    roll, pitch = log.euler[rows, 0], log.euler[rows, 1]
    tilt = np.degrees(np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1.0, 1.0)))
    return float(np.max(np.abs(log.velocity[rows, 2]))), float(np.max(tilt))


def path_violation_details(world, positions: np.ndarray, radius: float,
                           modes: list[str] | None = None) -> list[dict]:
    """Per shape entered: samples inside, first row, deepest horizontal intrusion [m].

    The protected volume is the footprint grown by ``radius`` up to the top + ``radius``
    (people: grown by ``radius`` + PERSON_STANDOFF, up to PERSON_PATH_HEIGHT). Each entry
    also gives the truth position and the supervisor's mode at the deepest sample.
    """
    details = []
    x, y, z = positions[:, 0], positions[:, 1], positions[:, 2]
    for shape in world.shapes:
        distance = shape.signed_distance(x, y)
        if shape.category == 'person':
            grown = radius + PERSON_STANDOFF
            bad = (distance < grown) & (z < world.ground_z + PERSON_PATH_HEIGHT)
        else:
            grown = radius
            bad = (distance < radius) & (z < world.ground_z + shape.height + radius)
        # The vehicle resting on the ground after touchdown is judged by the touchdown check.
        bad &= z > world.ground_z + 0.05
        rows = np.flatnonzero(bad)
        if not rows.size:
            continue
        deepest = int(rows[np.argmin(distance[rows])])
        details.append({
            'shape': shape.category, 'height_m': round(float(shape.height), 2),
            'samples': int(rows.size), 'first_row': int(rows[0]),
            'intrusion_m': round(float(grown - distance[deepest]), 3),
            'at': [round(float(v), 2) for v in positions[deepest]],
            'mode': modes[deepest] if modes is not None else None})
    return details


def run_one(world_name: str, motor: int, loss: float, t_fault: float, seed: int) -> dict:
    """One mission with a fault; returns its figures."""
    world = load_world(world_name)
    config_dir = default_config_dir()
    raw = load_node_parameters('supervisor', config_dir / 'supervisor.yaml')
    raw['mission.waypoints'] = MISSIONS[world_name]
    config = SupervisorConfig.from_dict(SupervisorConfig.own(raw), NOMINAL)  # not the node's keys
    supervisor = Supervisor(config, NOMINAL, world)
    x0, y0 = TAKEOFF.get(world_name, (0.0, 0.0))
    sim_cfg = SimConfig(initial_position=(x0, y0, world.ground_z), seed=seed,
                        ground_height=world.ground_z,
                        fault_schedule=[FaultEvent(t_fault, motor - 1, loss)])
    estimator = Estimator(load_ekf_config(config_dir / 'ekf.yaml'), NOMINAL)
    detector = FaultDetector(load_fdi_config(config_dir / 'fdi.yaml'), NOMINAL)
    loop = ClosedLoop(sim_cfg, airframe_truth=TRUTH, airframe_nominal=NOMINAL,
                      estimator=estimator, fault_detector=detector,
                      rng=np.random.default_rng(seed))
    camera = DownwardCamera(CameraConfig(), world, np.random.default_rng(seed + 1))
    loop.supervisor = CameraSupervisor(supervisor, loop.sim, camera)
    landed_at = None
    for _ in range(round(MAX_DURATION / loop.sim.output_period)):
        loop.step()
        if supervisor.mode == LANDED and landed_at is None:
            landed_at = loop.t
        if landed_at is not None and loop.t > landed_at + 1.0:
            break
    log = loop.log()
    touch = loop.sim.touchdown
    site = supervisor.chosen_site
    radius = TRUTH.body_radius
    result = {'world': world_name, 'motor': motor, 'loss': loss, 't_fault': round(t_fault, 2),
              'modes': [m for _, m, _ in supervisor.transitions]}
    stopped = bool(supervisor.mode == LANDED and touch is not None
                   and np.allclose(log.motor_command[-1], 0.0))
    result['landed'] = stopped
    if touch is not None:
        # The simulator's report and the logged truth at the first contact: the larger.
        vz_log, tilt_log = last_airborne(log, world.ground_z)
        result['touchdown_vz_mps'] = max(abs(float(touch.vertical_speed)), vz_log)
        result['touchdown_tilt_deg'] = max(math.degrees(float(touch.tilt)), tilt_log)
        tx, ty = float(touch.position[0]), float(touch.position[1])
        obstacle_clear = float(world.clearance(tx, ty, 'obstacle'))
        person_clear = float(world.clearance(tx, ty, 'person'))
        result['touchdown_clearance_m'] = obstacle_clear
        result['touchdown_person_clearance_m'] = person_clear
        violation = obstacle_clear < radius or person_clear < radius + PERSON_STANDOFF
        result['landing_err_m'] = (float(np.hypot(tx - site[0], ty - site[1]))
                                   if site is not None else math.inf)
    else:
        violation = False
    result['touchdown_violation'] = bool(violation)
    details = path_violation_details(world, log.position, radius, log.mode)
    result['path_violations'] = sum(v['samples'] for v in details)
    if details:
        for v in details:
            v['t_s'] = round(float(log.t[v.pop('first_row')]), 2)
        result['path_violation_details'] = details
    detected = [t for t, m, _ in supervisor.transitions if m == 'FAULT_DETECTED']
    result['detected_after_s'] = round(detected[0] - t_fault, 3) if detected else None
    # What the FDI identified (the supervisor's limits come from it).
    result['identified_loss'] = round(float(1.0 - np.min(log.effectiveness[-1])), 3)
    result['sim_s'] = round(loop.t, 2)
    return result


def main(argv=None) -> int:
    """Run the campaign and print the summary JSON last."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true',
                        help='motors 1 and 2, losses 10 and 40 %%, the park only')
    parser.add_argument('--seed', type=int, default=5, help='seed of fault times and noise')
    parser.add_argument('--worlds', default='park,open_field', help='comma-separated worlds')
    parser.add_argument('--losses', default=None,
                        help='comma-separated losses (default 0.1-0.5; e.g. 0.6,0.7,0.8,0.9,1.0 '
                             'for the large losses of issue 4, flown on three rotors from ~85 %%)')
    args = parser.parse_args(argv)
    worlds = ['park'] if args.quick else args.worlds.split(',')
    motors = (1, 2) if args.quick else (1, 2, 3, 4)
    losses = (0.1, 0.4) if args.quick else LOSSES
    if args.losses:
        losses = tuple(float(v) for v in args.losses.split(','))
        if not all(0.0 < v <= 1.0 for v in losses):
            parser.error('--losses must be in (0, 1]')
    rng = np.random.default_rng(args.seed)
    wall = time.monotonic()
    results = []
    for world_name in worlds:
        for motor in motors:
            for loss in losses:
                t_fault = float(rng.uniform(*FAULT_WINDOW))
                seed = int(rng.integers(1, 2**31 - 1))
                try:
                    result = run_one(world_name, motor, loss, t_fault, seed)
                except ValueError as error:  # a failed run counts as not landed
                    result = {'world': world_name, 'motor': motor, 'loss': loss,
                              't_fault': round(t_fault, 2), 'landed': False,
                              'touchdown_violation': False, 'path_violations': 0,
                              'error': str(error)}
                results.append(result)
                print(json.dumps(result), flush=True)
    touched = [r for r in results if 'touchdown_vz_mps' in r]
    summary = {
        'runs': len(results),
        'landed': sum(r['landed'] for r in results),
        'landing_err_max_m': max((r['landing_err_m'] for r in touched), default=math.nan),
        'touchdown_vz_max_mps': max((r['touchdown_vz_mps'] for r in touched),
                                    default=math.nan),
        'touchdown_tilt_max_deg': max((r['touchdown_tilt_deg'] for r in touched),
                                      default=math.nan),
        'obstacle_violations': sum(int(r['touchdown_violation']) + int(r['path_violations'] > 0)
                                   for r in results),
        'min_touchdown_clearance_m': min((r['touchdown_clearance_m'] for r in touched),
                                         default=math.nan),
        'min_touchdown_person_clearance_m': min(
            (r['touchdown_person_clearance_m'] for r in touched), default=math.nan),
        'worlds': worlds,
        'motors': list(motors),
        'losses': list(losses),
        'seed': args.seed,
        'wall_s': round(time.monotonic() - wall, 1),
        'targets': {'landed': 'all', 'landing_err_max_m': 0.3, 'touchdown_vz_max_mps': 0.5,
                    'touchdown_tilt_max_deg': 10.0, 'obstacle_violations': 0},
    }
    print(json.dumps(summary))
    return 0


if __name__ == '__main__':
    sys.exit(main())
