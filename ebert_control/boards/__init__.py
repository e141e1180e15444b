"""Sensor boards: framed serial protocol, parser, pseudo-terminal emulator."""
