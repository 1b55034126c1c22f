# Node `recorder`: records the graph to one MCAP bag (rosbag2 layout), log time = sim time.
/recorder:
  ros__parameters:
    use_sim_time: true
    # Bag path: *.mcap = one file; anything else = a rosbag2 directory (DIR/DIR_0.mcap +
    # metadata.yaml). "" = quadftc_<date>_<time>.mcap in the working directory.
    output: ""
    # [""] = every discovered topic (plus /parameter_events and /rosout).
    topics: [""]
    exclude_topics: [""]
    compression: lz4          # lz4 | zstd | none (mcap-python readers need `zstandard` for zstd)
    chunk_size: 262144        # [bytes] uncompressed; at most this much is lost on SIGKILL
    queue_depth: 1000         # [messages] per-topic reader history
    discovery_period: 0.1     # [s, wall] graph polling for new topics
    overwrite: false
    drop_republished: true    # a stamped message repeating one of the last on its topic byte for
                              # byte (the lockstep republish cascade) is written once
    summary_file: ""          # JSON summary (counts received/written/dropped) on close
