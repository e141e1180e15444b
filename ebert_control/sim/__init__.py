"""MuJoCo simulation of eBert: model generation, headless runs, experiments."""
