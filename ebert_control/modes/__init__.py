"""Modal analysis: linear modes and nonlinear normal modes (brake orbits)."""
