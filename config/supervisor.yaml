# AELA supervisor (docs/aela.md): fault decision table, mission, landing-site detection,
# emergency trajectory, touchdown, health watchdog. Keys map one to one onto
# core/supervisor.SupervisorConfig.from_dict; `ros2 param describe /supervisor NAME` has units.
/supervisor:
  ros__parameters:
    use_sim_time: true
    airframe_file: ''                  # '' = the package's (nominal section)
    ts: 0.01                           # [s] estimator step; setpoint(k+1) from odom(k)
    lockstep: true
    input_timeout: 0.5                 # [s wall] compute with a stale fdi_status after this
    marker_period: 0.2                 # [s sim] /aela/markers
    # --- decision table
    minor_loss: 0.10                   # [-] below: continue the mission
    minor_loss_margin: 0.02            # [-] ... by this much (FDI estimate uncertainty)
    major_loss: 0.50                   # [-] above (or a lost rotor): land at once, no yaw
    max_faulty_motors: 1               # more: land at once, yaw given up
    settle_rate: 0.35                  # [rad/s] roll/pitch rates below: recovered
    settle_speed: 0.5                  # [m/s] horizontal speed below: braked
    settle_time_min: 0.5               # [s] FAULT_DETECTED at least
    settle_time_max: 4.0               # [s] FAULT_DETECTED at most
    low_altitude: 1.5                  # [m] below: land in place
    immediate_radius: 4.0              # [m] a "land at once" uses a known site this close
    site_wait: 4.0                     # [s] hover for a site, then search for one
    site_search_time: 60.0             # [s] search at most, then the least bad site / in place
    site_search_radius: 20.0           # [m] per axis around where the search began
    site_search_spacing: 6.0           # [m] between the search's legs
    health_timeout: 0.2                # [s sim] missing odom / controller output -> FAILSAFE
    health_wall_timeout: 0.2           # [s wall] ... and silent this long (0 = sim time only)
    on_foreign_publisher: failsafe     # a second writer on a control/estimate topic: failsafe | report
    failsafe_descent_rate: 0.5         # [m/s]
    # --- plan clock: wait for a vehicle that falls behind its plan (three rotors drift)
    plan_slow_error: 0.5               # [m] horizontally behind the plan: it slows down
    plan_stop_error: 1.5               # [m] ... and stops here until the vehicle is back
    plan_wait_max: 60.0                # [s] plan time lost at most per plan, then it runs on
    plan_rate_time: 0.5                # [s] the clock's rate changes by 1 in this time
    world: open_field                  # config/worlds/NAME.yaml: only its ground height is used
    use_fdi: true                      # false: /fdi/status ignored (no fault response)
    # --- mission (the scenario runner sets mission.*); take-off to the first height
    mission:
      waypoints: [0.0, 0.0, 6.0, 20.0, 0.0, 6.0, 20.0, 20.0, 6.0]  # x, y, z triples [m, map]
      cruise_speed_mps: 2.0            # [m/s] capped by the (reduced) limits
      heading_rate_radps: 0.0          # [rad/s] constant heading rate during the mission
      yaw: 0.0                         # [rad] heading at the mission start
      end: hold                        # hold | land
      on_fault: land                   # 10-50 % loss: land (at the best site) | continue
    takeoff_height: 0.2                # [m] lower than this: on the ground
    ground_z: 0.0                      # [m, map] (the world's ground height if it has one)
    rest_height: 0.0                   # [m] base_link above the ground when landed
    # --- nominal limits (reduced after a fault from the thrust margin)
    speed_xy: 3.0                      # [m/s]
    climb_rate: 1.5                    # [m/s]
    descent_rate: 1.5                  # [m/s]
    accel_xy: 2.0                      # [m/s^2]
    accel_up: 2.0                      # [m/s^2]
    accel_down: 2.0                    # [m/s^2]
    tilt_max_deg: 30.0                 # [deg]
    attitude_reserve: 0.1              # [-] of the weight, kept for attitude control
    accel_tilt_fraction: 0.6           # [-] of g tan(tilt) usable for acceleration
    stop_distance: 3.0                 # [m] horizontal speed limit: stop within this
    stop_height: 2.0                   # [m] descent rate limit: stop within this
    # --- landing manoeuvre and touchdown
    approach_altitude_min: 4.0         # [m] transit height at least (above obstacles)
    flare_height: 1.0                  # [m] final constant-rate descent starts here
    final_descent_rate: 0.3            # [m/s] touchdown speed aimed at
    sink_depth: 0.3                    # [m] final setpoint may go this far below ground
    touchdown_max_height: 0.4          # [m]
    touchdown_speed: 0.12              # [m/s] |vz| below: stopped
    touchdown_lag: 0.1                 # [m] estimate above the setpoint by at least
    touchdown_confirm_time: 0.2        # [s]
    # --- landing-site detection (grey levels of docs/simulator.md)
    vehicle_radius: 0.0                # [m] 0 = the airframe's body_radius
    site_margin: 0.5                   # [m] extra clearance to obstacles / unseen ground
    person_margin: 2.0                 # [m] extra clearance to people
    free_band: [110, 195]              # grey levels of free ground [lo, hi)
    person_band: [195, 256]            # grey levels of people; the rest is obstacle
    median_size: 3                     # [px]
    site_min_hits: 2                   # frames before a site may be chosen
    site_switch_margin: 1.0            # [m] a new site must be this much better
    site_associate_radius: 1.0         # [m]
    site_min_altitude: 1.0             # [m] no site detection below
    site_fallback_margin: 0.15         # [m] a least bad site: vehicle_radius + this free
