# recorder's parameters and their defaults (`--ros-args --params-file FILE`).
recorder:
  ros__parameters:
    output: ""             # bag path ('' = runs/<UTC time>)
    topics: [""]           # topics to record ([""] = every topic of the stack)
    split_size_mb: 0.0     # MB per bag, 0 = no split
    split_duration_s: 0.0  # s per bag, 0 = no split
    flush_period_s: 0.5    # s: a chunk is written at least this often (what a kill can lose)
    fsync: true            # fsync every chunk and metadata.yaml (survives power loss)
