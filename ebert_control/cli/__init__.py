"""Command-line tools."""
import json
import sys


def print_json(obj, default=None) -> None:
    """A tool's --json output: one JSON document on stdout."""
    json.dump(obj, sys.stdout, indent=2, default=default)
    sys.stdout.write("\n")
