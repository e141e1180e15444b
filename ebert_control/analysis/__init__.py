"""Offline analysis of recorded runs: frequencies, eta, amplification, velocity, plots, report."""
