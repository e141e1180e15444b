# recorder's parameters and their defaults (`--ros-args --params-file FILE`).
# Written by tools/param_tables.py from ebert_control/params.py; a test keeps them equal.
recorder:
  ros__parameters:
    output: ""             # bag path ('' = runs/<UTC time>)
    topics: [""]           # topics to record ([''] = every topic of the stack)
    split_size_mb: 0.0     # size of one bag (0: no split); MB; [0, 1e6]
    split_duration_s: 0.0  # duration of one bag (0: no split); s; [0, 1e6]
    flush_period_s: 0.5    # a chunk is written at least this often (what a kill can lose); s; [0.001, 60]
    fsync: true            # fsync every chunk and metadata.yaml (survives power loss)
