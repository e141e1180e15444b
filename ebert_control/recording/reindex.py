"""Rebuild a rosbag2 MCAP bag that was cut off (killed recorder, power lost, disk full): the
MCAP summary and indexes from the chunks that are complete, and metadata.yaml from what the
file holds.

The original file is left as it is until its repaired copy is complete: the copy is written
beside it, fsynced, and renamed over it (then metadata.yaml the same way), so a reindex cut
off in turn leaves the bag as it was or repaired, and can be run again.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from . import mcap
from .bag import fsync_dir, metadata_yaml, write_atomically


@dataclass
class FileReport:
    path: Path
    size: int
    complete: bool                       # had its summary and footer: nothing to rebuild
    rebuilt: bool = False
    good_end: int = 0
    stopped: str = ""
    chunks: int = 0
    counts: dict = field(default_factory=dict)       # topic -> messages in the repaired file
    start_ns: int = 0
    end_ns: int = 0
    metadata_counts: dict | None = None              # topic -> what the old metadata.yaml said

    @property
    def messages(self) -> int:
        return sum(self.counts.values())


class ReindexError(RuntimeError):
    pass


def _natural(p: Path):
    return [int(x) if x.isdigit() else x for x in re.split(r"(\d+)", p.name)]


def _old_metadata(bag: Path) -> dict:
    """The bag's metadata.yaml as a dict ({} when missing or unreadable)."""
    path = bag / "metadata.yaml"
    if not path.is_file():
        return {}
    try:
        import yaml

        info = yaml.safe_load(path.read_text()).get("rosbag2_bagfile_information") or {}
        return info if isinstance(info, dict) else {}
    except Exception:  # noqa: BLE001 - a torn or foreign metadata.yaml is rebuilt from the file
        return {}


def mcap_files(bag: Path) -> list[Path]:
    if bag.is_file() and bag.suffix == ".mcap":
        raise ReindexError(f"{bag}: give the bag directory (the one holding {bag.name})")
    if not bag.is_dir():
        raise ReindexError(f"{bag}: no such bag directory")
    files = sorted((p for p in bag.iterdir() if p.suffix == ".mcap" and p.is_file()), key=_natural)
    if not files:
        if any(p.suffix == ".db3" for p in bag.iterdir()):
            raise ReindexError(f"{bag}: a SQLite bag (only MCAP bags are reindexed; try `ros2 bag reindex`)")
        raise ReindexError(f"{bag}: no .mcap file in it")
    return files


def _refuse_foreign(files: list[Path]) -> None:
    for f in files:
        if why := not_mcap(f):
            raise ReindexError(f"{why}: nothing to reindex")


SQLITE_MAGIC = b"SQLite format 3\x00"


def _head(path: Path, n: int) -> bytes:
    with path.open("rb") as fh:
        return fh.read(n)


def not_mcap(f: Path) -> str:
    """'' if `f` starts as an MCAP file does, else the sentence saying it is not one."""
    head = _head(f, len(mcap.MAGIC))
    if head == mcap.MAGIC:
        return ""
    what = "empty" if not head else ("a SQLite file" if _head(f, 16) == SQLITE_MAGIC else
                                     f"it starts with {head[:8]!r}, not the MCAP magic")
    return f"{f} is not an MCAP file ({what})"


def not_a_bag(path) -> str:
    """'' if `path` can be a bag (a rosbag2 directory, an MCAP or SQLite file), else why not,
    naming the file: a file that is neither, a directory whose .mcap files are not MCAP or
    that holds no bag file."""
    path = Path(path)
    if path.is_file():
        if _head(path, 16) == SQLITE_MAGIC or not not_mcap(path):
            return ""
        return f"{not_mcap(path)}; a bag is a rosbag2 directory, or an .mcap or .db3 file"
    if not path.is_dir():
        return f"{path}: no such bag"
    files = [p for p in path.iterdir() if p.is_file()]
    for f in sorted(p for p in files if p.suffix == ".mcap"):
        if why := not_mcap(f):
            return why
    if not any(p.suffix in (".mcap", ".db3") for p in files):
        return f"{path}: not a bag (no .mcap or .db3 file in it)"
    return ""


def check(bag) -> str:
    """'' if every MCAP file of the bag has its summary and metadata.yaml is there, else what
    is wrong (one sentence naming the file)."""
    bag = Path(bag)
    try:
        files = mcap_files(bag)
    except ReindexError:
        return ""                                       # not an MCAP bag: not ours to judge
    for f in files:
        if not_mcap(f):
            return ""                                   # not MCAP at all: not_a_bag says so
        size = f.stat().st_size
        with f.open("rb") as fh:
            if size >= 8 + 37:
                fh.seek(size - 8)
                if fh.read(8) == mcap.MAGIC:
                    continue
        return (f"{f} was cut off (it has no MCAP summary and footer: the recording stopped without "
                f"closing it, e.g. killed or out of power)")
    if not (bag / "metadata.yaml").is_file():
        return f"{bag} has no metadata.yaml (the recording stopped before writing it)"
    return ""


def reindex(bag, dry_run: bool = False) -> list[FileReport]:
    """Repair every MCAP file of `bag` that lacks its summary, then write metadata.yaml from
    the files. dry_run: only report. Raises ReindexError for what is not a repairable bag."""
    bag = Path(bag)
    files = mcap_files(bag)
    _refuse_foreign(files)
    old = _old_metadata(bag)
    old_topics = {t.get("topic_metadata", {}).get("name"): t for t in old.get("topics_with_message_count") or []}
    reports, topic_meta = [], {}
    for f in files:
        try:
            s = mcap.scan(f)
        except (mcap.McapError, OSError) as exc:
            raise ReindexError(str(exc)) from None
        rep = FileReport(f, s.size, s.complete, good_end=s.good_end, stopped=s.stopped, chunks=len(s.chunks))
        counts = s.channel_counts()
        for cid, (sid, topic, enc, meta) in sorted(s.channels.items()):
            schema = s.schemas.get(sid, ("", "", b""))[0]
            rep.counts[topic] = rep.counts.get(topic, 0) + counts.get(cid, 0)
            o = old_topics.get(topic, {}).get("topic_metadata", {})
            topic_meta.setdefault(topic, {
                "name": topic, "type": schema or o.get("type", ""), "serialization_format": enc or "cdr",
                "offered_qos_profiles": meta.get("offered_qos_profiles", o.get("offered_qos_profiles", "")),
                "type_description_hash": o.get("type_description_hash", meta.get("topic_type_hash", ""))})
        starts = [c.start for c in s.chunks if c.index]
        ends = [c.end for c in s.chunks if c.index]
        rep.start_ns, rep.end_ns = min(starts, default=0), max(ends, default=0)
        if old_topics:
            rep.metadata_counts = {k: v.get("message_count", 0) for k, v in old_topics.items()}
        if not s.complete and not dry_run:
            if not s.channels:
                raise ReindexError(f"{f}: nothing to recover (the file ends at byte {s.size}, before any channel "
                                   "or complete chunk)")
            topics = [dict(topic_meta[topic], message_count=rep.counts[topic]) for topic in rep.counts]
            serialized = metadata_yaml(f.name, topics, rep.start_ns, rep.end_ns)
            inner = serialized.split("\n", 1)[1]            # rosbag2 stores the mapping under the key
            meta = [(name, items) for name, items in s.metadata if name != "rosbag2"]
            meta.append(("rosbag2", {"serialized_metadata": _dedent(inner)}))
            tmp = f.with_name(f".{f.name}.reindex")
            try:
                mcap.rebuild(s, tmp, meta)
                os.replace(tmp, f)
                fsync_dir(f.parent)
            except OSError as exc:
                try:
                    tmp.unlink()
                except OSError:
                    pass
                raise ReindexError(f"{f}: writing the repaired copy failed: {exc.strerror or exc} "
                                   "(the original is unchanged)") from None
            rep.rebuilt = True
        reports.append(rep)
    if not dry_run:
        _write_bag_metadata(bag, reports, topic_meta, old)
    return reports


def _dedent(text: str) -> str:
    return "\n".join(line[2:] if line.startswith("  ") else line for line in text.splitlines()).strip()


def _write_bag_metadata(bag: Path, reports: list[FileReport], topic_meta: dict, old: dict) -> None:
    """metadata.yaml for all the bag's files (one entry per file), atomically."""
    totals: dict = {}
    for r in reports:
        for t, n in r.counts.items():
            totals[t] = totals.get(t, 0) + n
    topics = [dict(topic_meta[t], message_count=n) for t, n in totals.items()]
    with_msgs = [r for r in reports if r.messages]
    start = min((r.start_ns for r in with_msgs), default=0)
    end = max((r.end_ns for r in with_msgs), default=0)
    custom = old.get("custom_data") if isinstance(old.get("custom_data"), dict) else None   # e.g. the calibration used
    text = metadata_yaml(reports[0].path.name, topics, start, end, custom)
    if len(reports) > 1:                                 # list every file
        head, _, rest = text.partition("  relative_file_paths:\n")
        tail = rest.split("  custom_data:", 1)[1]
        lines = ["  relative_file_paths:"] + [f"  - '{r.path.name}'" for r in reports] + ["  files:"]
        for r in reports:
            lines += [f"  - path: '{r.path.name}'", "    starting_time:",
                      f"      nanoseconds_since_epoch: {r.start_ns if r.messages else 0}", "    duration:",
                      f"      nanoseconds: {max(0, r.end_ns - r.start_ns) if r.messages else 0}",
                      f"    message_count: {r.messages}"]
        text = head + "\n".join(lines) + "\n  custom_data:" + tail
    if old.get("ros_distro") and old.get("ros_distro") != "jazzy":
        text = text.replace("ros_distro: jazzy", f"ros_distro: {old['ros_distro']}")
    write_atomically(bag / "metadata.yaml", text.encode())


def describe(rep: FileReport) -> list[str]:
    """What happened to one file, for people."""
    from datetime import UTC, datetime

    def when(ns):
        return datetime.fromtimestamp(ns / 1e9, UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + " UTC"

    out = []
    if rep.complete:
        out.append(f"{rep.path}: complete ({rep.size} bytes, summary and footer present): not rebuilt")
    else:
        lost = rep.size - rep.good_end
        out.append(f"{rep.path}: {'rebuilt' if rep.rebuilt else 'would rebuild'} from {rep.chunks} complete chunks")
        out.append(f"  the file ended at byte {rep.size}: {rep.stopped}; kept bytes up to {rep.good_end}"
                   + (f", dropped the {lost} bytes after" if lost else ""))
    if rep.messages:
        out.append(f"  {rep.messages} messages from {when(rep.start_ns)} to {when(rep.end_ns)} "
                   f"({(rep.end_ns - rep.start_ns) / 1e9:.3f} s)")
    else:
        out.append("  no messages")
    width = max((len(t) for t in rep.counts), default=0)
    for topic, n in rep.counts.items():
        said = rep.metadata_counts.get(topic) if rep.metadata_counts else None
        out.append(f"    {topic:<{width}} {n:8d}" + ("" if said is None else f"   (metadata.yaml said {said})"))
    return out
