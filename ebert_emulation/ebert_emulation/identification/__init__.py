"""Simulated identification recordings (the robot as the identification would record it)."""
