"""ebert-bag: tools for recorded bags.

  ebert-bag reindex BAG [BAG ...]     rebuild a cut-off MCAP bag (killed recorder, power lost,
                                      disk full): its summary, indexes and metadata.yaml
  ebert-bag reindex BAG --dry-run     only say what is there and what would be recovered

reindex reports, per file, where the file ended, how many messages per topic it recovered and
their time range. The original file stays as it is until the repaired copy is complete
(written beside it, fsynced, renamed over it). Exit status 0 when every bag is readable after
it, 2 when one is not a bag or holds nothing to recover.
"""
from __future__ import annotations

import argparse
import sys

from . import print_json


def cmd_reindex(args) -> int:
    from ..recording.reindex import ReindexError, describe, reindex

    status, records = 0, []
    for bag in args.bags:
        try:
            reports = reindex(bag, dry_run=args.dry_run)
        except ReindexError as exc:
            print(f"ebert-bag reindex: {exc}", file=sys.stderr)
            status = 2
            continue
        for r in reports:
            records.append({"file": str(r.path), "size": r.size, "complete": r.complete, "rebuilt": r.rebuilt,
                            "kept_bytes": r.good_end, "ended": r.stopped, "chunks": r.chunks,
                            "messages": r.counts, "start_ns": r.start_ns, "end_ns": r.end_ns})
            if not args.json:
                print("\n".join(describe(r)))
        if not args.json and not args.dry_run:
            print(f"{bag}: metadata.yaml written; the bag reads with rosbags, ros2 bag and the mcap tools")
    if args.json:
        print_json({"files": records})
    return status


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ebert-bag", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("reindex", help="rebuild a cut-off MCAP bag's summary, indexes and metadata.yaml")
    r.add_argument("bags", nargs="+", help="rosbag2 bag directories")
    r.add_argument("--dry-run", action="store_true", help="report only, change nothing")
    r.add_argument("--json", action="store_true", help="the report as JSON on stdout")
    r.set_defaults(func=cmd_reindex)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
