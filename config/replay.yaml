# Node `replay`: publishes a bag back over DDS (frames by message stamp, /clock included).
/replay:
  ros__parameters:
    use_sim_time: false       # replay paces by the wall clock; it publishes /clock itself
    bag: ""                   # .mcap file or rosbag2 directory [path]
    rate: 1.0                 # 1 = real time, N = N x, 0 = as fast as possible
    topics: [""]              # [""] = every recorded topic
    exclude_topics: [""]
    remap: [""]               # e.g. ["/sim/imu:=/replayed/imu"]
    clock: auto               # auto | recorded | generated | none
    order: stamp              # stamp | log
    # "As fast as the subscribers take it": after each frame holding a pace_inputs topic,
    # wait until pace_topic carries a stamp >= that frame's (or pace_timeout passes).
    pace_topic: ""            # e.g. /fdi/status
    pace_inputs: ["/sim/imu"]
    pace_timeout: 1.0         # [s, wall]
    wait_for_topics: [""]     # start once each of these has a subscriber
    start_delay: 0.5          # [s, wall] after the subscribers appear
    queue_depth: 1000         # [messages] publisher history
    exit_when_done: true
