"""MCAP files as rosbag2 stores them, written so that a file cut off at any byte keeps every
chunk written before the cut, and read back record by record to rebuild such a file.

Layout written (MCAP spec v0, the one rosbag2 and rosbags write): magic, Header, the Schema and
Channel records (outside chunks, flushed at open), then one Chunk record (uncompressed, with
its CRC-32) followed by its MessageIndex records per flush, written with one os.write() each;
on close DataEnd, the summary (schemas, channels, chunk indexes, metadata index, statistics),
the summary offsets, Footer and magic. A reader that needs the summary (rosbags, the indexed
`mcap` reader) reads a file only once its summary is there: `rebuild()` writes it for a file
without one, from the chunks that are complete and whose CRC matches.

Invariants:
- records are appended; bytes once written are never rewritten, except that a failed write is
  truncated away (the file then ends after the last complete chunk);
- `scan()` stops at the first record that is incomplete, has an unknown opcode, or is a chunk
  whose content does not match its CRC; everything before it is returned and nothing after it;
- `rebuild()` never modifies its input file: it writes a new file (the caller renames it).
"""
from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass, field

MAGIC = b"\x89MCAP0\r\n"
MAX_TIME = 2**63 - 1

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F
KNOWN_OPS = frozenset(range(0x01, 0x10))

# opcode, record length, channel id, sequence, log time, publish time (then the payload)
MESSAGE_HEADER = struct.Struct("<BQHIQQ")
INDEX_ENTRY = struct.Struct("<QQ")
RECORD_HEADER = struct.Struct("<BQ")


class McapError(RuntimeError):
    pass


def _string(s: str) -> bytes:
    b = s.encode()
    return struct.pack("<I", len(b)) + b


def _bytes32(b: bytes) -> bytes:
    return struct.pack("<I", len(b)) + b


def _record(op: int, body: bytes) -> bytes:
    return RECORD_HEADER.pack(op, len(body)) + body


def _string_map(items: dict) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in items.items())
    return _bytes32(body)


def header_record(library: str) -> bytes:
    return _record(OP_HEADER, _string("ros2") + _string(library))


def schema_record(sid: int, name: str, encoding: str, data: bytes) -> bytes:
    return _record(OP_SCHEMA, struct.pack("<H", sid) + _string(name) + _string(encoding) + _bytes32(data))


def channel_record(cid: int, sid: int, topic: str, encoding: str, metadata: dict) -> bytes:
    return _record(OP_CHANNEL, struct.pack("<HH", cid, sid) + _string(topic) + _string(encoding)
                   + _string_map(metadata))


def metadata_record(name: str, items: dict) -> bytes:
    return _record(OP_METADATA, _string(name) + _string_map(items))


@dataclass
class ChunkInfo:
    """One complete chunk: where it is, its time range and its messages per channel."""
    offset: int                      # of the chunk record's opcode
    length: int                      # the whole chunk record (opcode and length included)
    start: int
    end: int
    uncompressed_size: int
    compression: str
    compressed_size: int
    index: dict                      # channel id -> bytes of packed (log time, offset) pairs
    message_index_length: int = 0

    def counts(self) -> dict:
        return {cid: len(ix) // INDEX_ENTRY.size for cid, ix in self.index.items()}


def chunk_parts(start: int, end: int, records, index: dict) -> tuple[bytes, bytes]:
    """The Chunk record (uncompressed, with CRC) of `records` and its MessageIndex records:
    (what goes before `records`, what goes after), so that the records are written as they
    are, never copied (zlib.crc32 and os.writev run without the interpreter lock)."""
    body = struct.pack("<QQQI", start, end, len(records), zlib.crc32(records)) + _string("") + \
        struct.pack("<Q", len(records))
    head = RECORD_HEADER.pack(OP_CHUNK, len(body) + len(records)) + body
    return head, message_index_records(index)[0]


def message_index_records(index: dict) -> tuple[bytes, dict]:
    """MessageIndex records and each one's offset relative to the first."""
    out, offsets, pos = [], {}, 0
    for cid in sorted(index):
        rec = _record(OP_MESSAGE_INDEX, struct.pack("<H", cid) + _bytes32(bytes(index[cid])))
        offsets[cid] = pos
        pos += len(rec)
        out.append(rec)
    return b"".join(out), offsets


def summary(data_end_offset: int, schemas: list[bytes], channels: list[bytes], chunks: list[ChunkInfo],
            metadata: list[tuple[str, bytes]], channel_counts: dict) -> bytes:
    """DataEnd, then the summary section, summary offsets, Footer and magic, for a file whose
    data section ends at `data_end_offset` (where this buffer is written). metadata: (name,
    Metadata record) pairs, written before DataEnd and indexed."""
    out = bytearray()
    meta_index = []
    for name, rec in metadata:
        meta_index.append((data_end_offset + len(out), len(rec), name))
        out += rec
    out += _record(OP_DATA_END, struct.pack("<I", 0))
    def pos():
        return data_end_offset + len(out)
    groups = []
    for op, recs in ((OP_SCHEMA, schemas), (OP_CHANNEL, channels)):
        if recs:
            s = pos()
            for r in recs:
                out += r
            groups.append((op, s, pos() - s))
    if chunks:
        s = pos()
        for c in chunks:
            at = c.offset + c.length                  # its MessageIndex records follow it, by channel id
            ix_offsets = {}
            for cid in sorted(c.index):
                ix_offsets[cid] = at
                at += RECORD_HEADER.size + 2 + 4 + len(c.index[cid])
            ix_map = b"".join(struct.pack("<HQ", cid, off) for cid, off in ix_offsets.items())
            body = struct.pack("<QQQQ", c.start, c.end, c.offset, c.length) + _bytes32(ix_map) + \
                struct.pack("<Q", at - c.offset - c.length) + _string(c.compression) + \
                struct.pack("<QQ", c.compressed_size, c.uncompressed_size)
            out += _record(OP_CHUNK_INDEX, body)
        groups.append((OP_CHUNK_INDEX, s, pos() - s))
    if meta_index:
        s = pos()
        for off, length, name in meta_index:
            out += _record(OP_METADATA_INDEX, struct.pack("<QQ", off, length) + _string(name))
        groups.append((OP_METADATA_INDEX, s, pos() - s))
    s = pos()
    starts = [c.start for c in chunks if c.index]
    ends = [c.end for c in chunks if c.index]
    stats = struct.pack("<QHIIIIQQ", sum(channel_counts.values()), len(schemas), len(channels), 0, len(metadata),
                        len(chunks), min(starts, default=0), max(ends, default=0))
    stats += _bytes32(b"".join(struct.pack("<HQ", cid, n) for cid, n in sorted(channel_counts.items())))
    out += _record(OP_STATISTICS, stats)
    groups.append((OP_STATISTICS, s, pos() - s))
    summary_start = data_end_offset + len(_record(OP_DATA_END, b"\0" * 4)) + sum(len(r) for _, r in metadata)
    offsets_start = pos()
    for op, start, length in groups:
        out += _record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, start, length))
    out += _record(OP_FOOTER, struct.pack("<QQI", summary_start, offsets_start, 0))
    out += MAGIC
    return bytes(out)


# ---- reading a file record by record ---------------------------------------------------------

@dataclass
class Scan:
    """What `scan()` found in one MCAP file."""
    path: str
    size: int
    header: bytes = b""                               # the Header record as written
    schemas: dict = field(default_factory=dict)       # id -> (name, encoding, data)
    channels: dict = field(default_factory=dict)      # id -> (schema id, topic, encoding, metadata dict)
    chunks: list = field(default_factory=list)        # ChunkInfo, in file order
    metadata: list = field(default_factory=list)      # (name, dict)
    good_end: int = 0                                 # end of the last complete record kept
    complete: bool = False                            # Footer and closing magic present
    stopped: str = ""                                 # why the scan stopped before the end, if it did
    loose_messages: int = 0                           # messages outside chunks (not recovered)

    def channel_counts(self) -> dict:
        out: dict = {}
        for c in self.chunks:
            for cid, n in c.counts().items():
                out[cid] = out.get(cid, 0) + n
        return out


def _read_string(b: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", b, pos)
    pos += 4
    if pos + n > len(b):
        raise McapError("string runs past its record")
    return b[pos:pos + n].decode(), pos + n


def _read_map(b: bytes, pos: int) -> tuple[dict, int]:
    (n,) = struct.unpack_from("<I", b, pos)
    end = pos + 4 + n
    pos += 4
    out = {}
    while pos < end:
        k, pos = _read_string(b, pos)
        v, pos = _read_string(b, pos)
        out[k] = v
    return out, end


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        try:
            from compression import zstd  # Python 3.14
        except ImportError:
            from backports import zstd
        return zstd.decompress(data)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise McapError(f"chunk compression {compression!r} is not supported")


def _parse_schema_channel(op: int, body: bytes, scan: Scan) -> None:
    if op == OP_SCHEMA:
        (sid,) = struct.unpack_from("<H", body, 0)
        name, pos = _read_string(body, 2)
        enc, pos = _read_string(body, pos)
        (n,) = struct.unpack_from("<I", body, pos)
        scan.schemas[sid] = (name, enc, body[pos + 4:pos + 4 + n])
    else:
        cid, sid = struct.unpack_from("<HH", body, 0)
        topic, pos = _read_string(body, 4)
        enc, pos = _read_string(body, pos)
        meta, _ = _read_map(body, pos)
        scan.channels[cid] = (sid, topic, enc, meta)


def _chunk_info(offset: int, body: bytes, scan: Scan) -> ChunkInfo:
    """Parse a chunk record's body; check its CRC; index its messages. Raises McapError."""
    start, end, usize, crc = struct.unpack_from("<QQQI", body, 0)
    compression, pos = _read_string(body, 28)
    (csize,) = struct.unpack_from("<Q", body, pos)
    pos += 8
    if pos + csize > len(body):
        raise McapError("chunk data runs past its record")
    records = _decompress(compression, body[pos:pos + csize], usize)
    if len(records) != usize:
        raise McapError(f"chunk holds {len(records)} bytes, its header says {usize}")
    if crc and zlib.crc32(records) != crc:
        raise McapError("chunk checksum mismatch")
    index: dict = {}
    p = 0
    while p < usize:
        if p + 9 > usize:
            raise McapError("record header runs past the chunk")
        op, n = RECORD_HEADER.unpack_from(records, p)
        if p + 9 + n > usize:
            raise McapError("record runs past the chunk")
        if op == OP_MESSAGE:
            cid, _seq, log_time = struct.unpack_from("<HIQ", records, p + 9)
            index.setdefault(cid, bytearray()).extend(INDEX_ENTRY.pack(log_time, p))
        elif op in (OP_SCHEMA, OP_CHANNEL):
            _parse_schema_channel(op, records[p + 9:p + 9 + n], scan)
        p += 9 + n
    return ChunkInfo(offset, 9 + len(body), start, end, usize, compression, csize, index)


def scan(path) -> Scan:
    """Read an MCAP file from its start, record by record, as far as it is intact."""
    path = os.fspath(path)
    size = os.path.getsize(path)
    s = Scan(path, size)
    with open(path, "rb") as f:
        if f.read(8) != MAGIC:
            raise McapError(f"{path}: not an MCAP file (no MCAP magic at its start)")
        pos = 8
        s.good_end = pos
        while True:
            head = f.read(9)
            if len(head) == 0:
                s.stopped = "the file ends after a complete record, before its summary and footer"
                break
            if len(head) < 9:
                s.stopped = f"a record header at byte {pos} is cut off ({len(head)} of 9 bytes)"
                break
            op, n = RECORD_HEADER.unpack(head)
            if op not in KNOWN_OPS:
                s.stopped = f"byte {pos} holds no record (opcode 0x{op:02x}{', zeros' if head == bytes(9) else ''})"
                break
            if n > size - pos - 9:
                s.stopped = (f"a record (opcode 0x{op:02x}) at byte {pos} is cut off: {size - pos - 9} of its "
                             f"{n} bytes are in the file")
                break
            if op == OP_FOOTER:
                tail = f.read(n + 8)
                s.complete = len(tail) == n + 8 and tail[-8:] == MAGIC
                if not s.complete:
                    s.stopped = f"the footer at byte {pos} is not followed by the closing magic"
                break
            body = f.read(n)
            try:
                if op == OP_HEADER:
                    s.header = head + body
                elif op in (OP_SCHEMA, OP_CHANNEL):
                    _parse_schema_channel(op, body, s)
                elif op == OP_CHUNK:
                    s.chunks.append(_chunk_info(pos, body, s))
                elif op == OP_METADATA:
                    name, p = _read_string(body, 0)
                    s.metadata.append((name, _read_map(body, p)[0]))
                elif op == OP_MESSAGE:
                    s.loose_messages += 1
                elif op == OP_DATA_END:
                    # the summary repeats what the data section holds: only the footer matters
                    s.good_end = pos + 9 + n
                    f.seek(max(s.good_end, size - 37))
                    tail = f.read()
                    s.complete = len(tail) == 37 and tail[:9] == RECORD_HEADER.pack(OP_FOOTER, 20) and \
                        tail[-8:] == MAGIC
                    if not s.complete:
                        s.stopped = f"the summary after byte {s.good_end} is cut off (no footer at the end)"
                    break
            except (McapError, struct.error, UnicodeDecodeError) as exc:
                s.stopped = f"the record (opcode 0x{op:02x}) at byte {pos} is damaged: {exc}"
                break
            pos += 9 + n
            if op != OP_SUMMARY_OFFSET:
                s.good_end = pos
    if not s.header:
        raise McapError(f"{path}: nothing to recover: the file ends at byte {size}, before its MCAP header is complete")
    return s


def rebuild(s: Scan, out_path, metadata: list | None = None) -> int:
    """Write a complete MCAP file at out_path from what `s` found: the header, schemas and
    channels, every complete chunk (copied byte for byte) with MessageIndex records built from
    its content, the Metadata records (`metadata`: (name, dict) pairs, default those found),
    then the summary. Returns the number of messages written. fsyncs the file."""
    schemas = [schema_record(sid, *v) for sid, v in sorted(s.schemas.items())]
    channels = [channel_record(cid, sid, topic, enc, meta)
                for cid, (sid, topic, enc, meta) in sorted(s.channels.items())]
    fd = os.open(out_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        with open(s.path, "rb") as src, os.fdopen(fd, "wb", closefd=False) as out:
            out.write(MAGIC)
            out.write(s.header)
            for r in schemas + channels:
                out.write(r)
            written = []
            for c in s.chunks:
                src.seek(c.offset)
                rec = src.read(c.length)
                at = out.tell()
                out.write(rec)
                ix, _ = message_index_records(c.index)
                out.write(ix)
                written.append(ChunkInfo(at, c.length, c.start, c.end, c.uncompressed_size, c.compression,
                                         c.compressed_size, c.index, len(ix)))
            meta = [(name, metadata_record(name, items)) for name, items in
                    (s.metadata if metadata is None else metadata)]
            out.write(summary(out.tell(), schemas, channels, written, meta, s.channel_counts()))
            out.flush()
        os.fsync(fd)
    finally:
        os.close(fd)
    return sum(s.channel_counts().values())
