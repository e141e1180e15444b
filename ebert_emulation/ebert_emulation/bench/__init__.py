"""The benchmark harness: `ebert-bench` and what it drives (cycle cost, fault runs, a synthetic
1 kHz publisher). Not imported by the nodes or the runtime core."""
