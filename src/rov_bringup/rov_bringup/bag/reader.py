"""Read rosbag2 MCAP bags (ours and rosbag2's), also when they were cut short.

The MCAP parsing is written out here against the MCAP spec (records, chunks,
summary, footer), independently of the ``mcap`` package the writer uses, so
the two check each other in the tests.

* A finalised file: the footer points to the summary section (schemas,
  channels, statistics, chunk indexes, metadata/attachment indexes); messages
  are read chunk by chunk, in file order.
* A file without a valid footer or summary (the recording process was
  killed): the data section is scanned record by record; every complete
  chunk is read, the incomplete tail is dropped, ``truncated`` is True and
  ``notes`` says what was dropped.
"""
from __future__ import annotations

import functools
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, NamedTuple

import yaml

from . import qos as _qos
from .errors import BagDamaged, BagError
from .resolve import import_message, regular_file
from .schema import split_type

MCAP_MAGIC = b"\x89MCAP0\r\n"
_Q = struct.Struct("<Q")
_I = struct.Struct("<I")
_H = struct.Struct("<H")
_HQ = struct.Struct("<HQ")
_MSG = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQI")
_STATS = struct.Struct("<QHIIIIQQ")
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = (
    0x0B, 0x0C, 0x0D, 0x0E, 0x0F)


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""
    name: str
    type: str
    count: int
    qos: list
    type_hash: str


class Attachment(NamedTuple):
    name: str
    media_type: str
    log_time_ns: int
    create_time_ns: int
    data: bytes


class _Schema(NamedTuple):
    id: int
    name: str
    encoding: str
    data: bytes


class _Channel(NamedTuple):
    id: int
    schema_id: int
    topic: str
    encoding: str
    metadata: dict


class _Stats(NamedTuple):
    message_count: int
    start: int
    end: int
    counts: dict


# --------------------------------------------------------------- primitives
def _str(buf, pos):
    (n,) = _I.unpack_from(buf, pos)
    return bytes(buf[pos + 4:pos + 4 + n]).decode("utf-8"), pos + 4 + n


def _strmap(buf, pos):
    (n,) = _I.unpack_from(buf, pos)
    pos += 4
    end = pos + n
    out = {}
    while pos < end:
        k, pos = _str(buf, pos)
        v, pos = _str(buf, pos)
        out[k] = v
    return out, end


def _u16u64map(buf, pos):
    (n,) = _I.unpack_from(buf, pos)
    pos += 4
    return dict(_HQ.unpack_from(buf, pos + 10 * i) for i in range(n // 10)), pos + n


def _parse_schema(b) -> _Schema:
    (sid,) = _H.unpack_from(b, 0)
    name, p = _str(b, 2)
    enc, p = _str(b, p)
    (n,) = _I.unpack_from(b, p)
    return _Schema(sid, name, enc, bytes(b[p + 4:p + 4 + n]))


def _parse_channel(b) -> _Channel:
    cid, sid = struct.unpack_from("<HH", b, 0)
    topic, p = _str(b, 4)
    enc, p = _str(b, p)
    meta, p = _strmap(b, p)
    return _Channel(cid, sid, topic, enc, meta)


def _parse_metadata(b):
    name, p = _str(b, 0)
    meta, _ = _strmap(b, p)
    return name, meta


def _parse_attachment(b) -> tuple[Attachment, bool]:
    log_time, create_time = struct.unpack_from("<QQ", b, 0)
    name, p = _str(b, 16)
    media, p = _str(b, p)
    (n,) = _Q.unpack_from(b, p)
    data = bytes(b[p + 8:p + 8 + n])
    (crc,) = _I.unpack_from(b, p + 8 + n)
    ok = crc == 0 or crc == zlib.crc32(b[:p + 8 + n])
    return Attachment(name, media, log_time, create_time, data), ok


def _decompress(compression: str, data, size: int) -> bytes:
    """A chunk's records; BagError for damaged bytes (zstd's ZstdError, lz4's RuntimeError)."""
    if compression == "":
        return bytes(data)
    try:
        if compression == "zstd":
            import zstandard
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        if compression == "lz4":
            import lz4.frame
            return lz4.frame.decompress(data)
    except Exception as exc:  # noqa: BLE001 - each library has its own error type
        raise BagError(f"a {compression} chunk is damaged and cannot be decompressed "
                       f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
    raise BagError(f"unsupported chunk compression {compression!r} (supported: '', zstd, lz4)")


def _chunk_records(body) -> bytes:
    """Uncompressed records of a Chunk record body (CRC checked)."""
    start, end, usize, crc = _CHUNK_HEAD.unpack_from(body, 0)
    comp, p = _str(body, 28)
    (n,) = _Q.unpack_from(body, p)
    records = _decompress(comp, body[p + 8:p + 8 + n], usize)
    if len(records) != usize:
        raise BagError(f"chunk holds {len(records)} bytes, header says {usize}")
    if crc != 0 and zlib.crc32(records) != crc:
        raise BagError("chunk CRC mismatch")
    return records


def _parse_chunk_index(b):
    start, end, offset, length = struct.unpack_from("<QQQQ", b, 0)
    idx, p = _u16u64map(b, 32)
    return offset, length, start, end, set(idx)


# --------------------------------------------------------------- the reader
class BagReader:
    """Open a rosbag2 MCAP bag directory (or one ``.mcap`` file).

    Attributes: ``topics``, ``metadata`` (MCAP Metadata records by name),
    ``attachments``, ``start_ns``/``end_ns`` (log times; None without
    messages), ``message_count``, ``bag_metadata`` (metadata.yaml's
    ``rosbag2_bagfile_information``, or None), ``truncated``, ``notes``,
    ``profile``, ``library``, ``schemas`` (type -> schema text).
    """

    def __init__(self, bag_dir):
        self.path = Path(bag_dir)
        if self.path.exists() and not self.path.is_dir():
            regular_file(self.path)
        self.notes: list[str] = []
        self.truncated = False
        self.bag_metadata = None
        if not self.path.exists():
            raise BagError(f"bag {str(self.path)!r} does not exist")
        if self.path.is_file():
            mcap = self.path
        else:
            mcap = self._find_mcap()
        self.mcap_path = mcap
        regular_file(mcap)   # a FIFO would block open() for ever
        try:
            self._f = open(mcap, "rb")
        except OSError as exc:
            raise BagError(f"cannot open {str(mcap)!r}: {exc}") from None
        try:
            self._open()
        except BaseException:
            self._f.close()
            raise

    # -------------------------------------------------------------- opening
    def _find_mcap(self) -> Path:
        meta_path = self.path / "metadata.yaml"
        files = []
        if meta_path.is_file():
            try:
                doc = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
                self.bag_metadata = doc["rosbag2_bagfile_information"]
                files = list(self.bag_metadata.get("relative_file_paths") or [])
                if self.bag_metadata.get("storage_identifier") not in (None, "mcap"):
                    raise BagError(f"{meta_path}: storage_identifier is "
                                   f"{self.bag_metadata.get('storage_identifier')!r}; "
                                   "only 'mcap' bags are supported")
            except (yaml.YAMLError, KeyError, TypeError, AttributeError, OSError) as exc:
                self.notes.append(f"metadata.yaml is unreadable ({exc}); reading the MCAP alone")
                self.bag_metadata = None
                files = []
        else:
            self.notes.append("no metadata.yaml (the recording was not closed); "
                              "reading the MCAP alone")
        if len(files) > 1:
            raise BagError(f"bag {str(self.path)!r} is split into {len(files)} files; "
                           "only single-file bags are supported")
        if files:
            p = self.path / Path(files[0]).name
            if not p.exists():
                raise BagError(f"metadata.yaml lists {files[0]!r} but {str(p)!r} does not exist")
            return p
        found = sorted(self.path.glob("*.mcap"))
        if not found:
            raise BagError(f"no .mcap file in bag directory {str(self.path)!r}")
        if len(found) > 1:
            raise BagError(f"several .mcap files in {str(self.path)!r}: "
                           f"{[f.name for f in found]}; cannot tell which one is the bag")
        return found[0]

    def _read(self, offset: int, n: int) -> bytes:
        self._f.seek(offset)
        return self._f.read(n)

    def _open(self):
        self._size = self._f.seek(0, 2)
        head = self._read(0, 8)
        if head != MCAP_MAGIC:
            raise BagError(f"{str(self.mcap_path)!r} is not an MCAP file (bad magic)")
        rec = self._read(8, 9)
        if len(rec) < 9 or rec[0] != OP_HEADER:
            raise BagError(f"{str(self.mcap_path)!r}: no MCAP header record after the magic")
        (n,) = _Q.unpack_from(rec, 1)
        body = self._read(17, n)
        if len(body) < n:
            raise BagError(f"{str(self.mcap_path)!r}: MCAP header record is cut off")
        self.profile, p = _str(body, 0)
        self.library, _ = _str(body, p)
        self._data_start = 17 + n
        if self.profile != "ros2":
            self.notes.append(f"MCAP profile is {self.profile!r}, not 'ros2'")

        self.schemas_by_id: dict[int, _Schema] = {}
        self.channels: dict[int, _Channel] = {}
        self.metadata: dict[str, dict] = {}
        self.attachments: list[Attachment] = []
        self._stats: _Stats | None = None
        self._units: list = []  # ('chunk', offset, length, channels) | ('msg', offset, length)

        if not self._read_summary():
            self.truncated = not self._footer_ok
            self._scan()
        self._finish()

    def _read_summary(self) -> bool:
        self._footer_ok = False
        if self._size < self._data_start + 37:
            self.notes.append(f"MCAP file is cut short ({self._size} bytes): no footer")
            return False
        tail = self._read(self._size - 37, 37)
        if tail[-8:] != MCAP_MAGIC or tail[0] != OP_FOOTER:
            self.notes.append("MCAP file has no footer (the recording was interrupted): "
                              "scanning the data section")
            return False
        _, length, summary_start, summary_offset_start, crc = _FOOTER.unpack_from(tail, 0)
        footer_start = self._size - 37
        if length != 20 or (summary_start and not
                            self._data_start <= summary_start <= footer_start):
            self.notes.append("MCAP footer is invalid: scanning the data section")
            return False
        self._footer_ok = True
        if summary_start == 0:
            self.notes.append("MCAP file has no summary section: scanning the data section")
            return False
        summary = self._read(summary_start, footer_start - summary_start)
        if crc != 0:
            c = zlib.crc32(summary)
            c = zlib.crc32(struct.pack("<BQQQ", OP_FOOTER, 20, summary_start, summary_offset_start), c)
            if c != crc:
                self.notes.append("MCAP summary CRC mismatch: scanning the data section")
                return False
        chunks = []
        pos = 0
        try:
            while pos < len(summary):
                op = summary[pos]
                (n,) = _Q.unpack_from(summary, pos + 1)
                b = memoryview(summary)[pos + 9:pos + 9 + n]
                if op == OP_SCHEMA:
                    s = _parse_schema(b)
                    self.schemas_by_id[s.id] = s
                elif op == OP_CHANNEL:
                    c = _parse_channel(b)
                    self.channels[c.id] = c
                elif op == OP_STATISTICS:
                    mc, _, _, _, _, _, start, end = _STATS.unpack_from(b, 0)
                    counts, _ = _u16u64map(b, _STATS.size)
                    self._stats = _Stats(mc, start, end, counts)
                elif op == OP_CHUNK_INDEX:
                    off, ln, _, _, chans = _parse_chunk_index(b)
                    chunks.append(("chunk", off, ln, chans))
                elif op == OP_METADATA_INDEX:
                    off, ln = struct.unpack_from("<QQ", b, 0)
                    rec = self._read(off, ln)
                    if len(rec) == ln and rec[0] == OP_METADATA:
                        name, meta = _parse_metadata(memoryview(rec)[9:])
                        self.metadata[name] = meta
                elif op == OP_ATTACHMENT_INDEX:
                    off, ln = struct.unpack_from("<QQ", b, 0)
                    rec = self._read(off, ln)
                    if len(rec) == ln and rec[0] == OP_ATTACHMENT:
                        att, ok = _parse_attachment(memoryview(rec)[9:])
                        if not ok:
                            self.notes.append(f"attachment {att.name!r}: CRC mismatch")
                        self.attachments.append(att)
                pos += 9 + n
        except (struct.error, UnicodeDecodeError) as exc:
            self.notes.append(f"MCAP summary is damaged ({exc}): scanning the data section")
            self.schemas_by_id.clear(); self.channels.clear(); self.metadata.clear()
            self.attachments.clear(); self._stats = None
            return False
        if self._stats is None or (self._stats.message_count and not chunks):
            # no statistics, or messages outside chunks: count them by a scan
            self.schemas_by_id.clear(); self.channels.clear(); self.metadata.clear()
            self.attachments.clear(); self._stats = None
            return False
        self._units = sorted(chunks, key=lambda u: u[1])
        return True

    def _scan(self):
        """Walk the data section; keep every complete record, stop at the cut."""
        pos = self._data_start
        size = self._size
        counts: dict[int, int] = {}
        start = end = None
        total = 0
        nchunks = 0

        def note_msg(ch, t):
            nonlocal start, end, total
            counts[ch] = counts.get(ch, 0) + 1
            total += 1
            start = t if start is None or t < start else start
            end = t if end is None or t > end else end

        cut = None
        while pos < size:
            head = self._read(pos, 9)
            if len(head) < 9:
                cut = f"an incomplete record header at byte {pos}"
                break
            op = head[0]
            (n,) = _Q.unpack_from(head, 1)
            if pos + 9 + n > size:
                what = {OP_CHUNK: "chunk", OP_MESSAGE: "message"}.get(op, f"record (opcode 0x{op:02x})")
                cut = f"an incomplete {what} at byte {pos} ({size - pos - 9} of {n} bytes present)"
                break
            if op == OP_FOOTER or op == OP_DATA_END:
                break
            if op in (OP_CHUNK, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_METADATA, OP_ATTACHMENT):
                body = memoryview(self._read(pos + 9, n))
                try:
                    if op == OP_CHUNK:
                        records = _chunk_records(body)
                        chans = set()
                        for kind, val in _walk_chunk(records):
                            if kind == OP_MESSAGE:
                                note_msg(val[0], val[1])
                                chans.add(val[0])
                            elif kind == OP_SCHEMA:
                                self.schemas_by_id.setdefault(val.id, val)
                            elif kind == OP_CHANNEL:
                                self.channels.setdefault(val.id, val)
                        self._units.append(("chunk", pos, 9 + n, chans))
                        nchunks += 1
                    elif op == OP_SCHEMA:
                        s = _parse_schema(body)
                        self.schemas_by_id.setdefault(s.id, s)
                    elif op == OP_CHANNEL:
                        c = _parse_channel(body)
                        self.channels.setdefault(c.id, c)
                    elif op == OP_MESSAGE:
                        ch, _, t, _ = _MSG.unpack_from(body, 0)
                        note_msg(ch, t)
                        self._units.append(("msg", pos, 9 + n, {ch}))
                    elif op == OP_METADATA:
                        name, meta = _parse_metadata(body)
                        self.metadata[name] = meta
                    elif op == OP_ATTACHMENT:
                        att, ok = _parse_attachment(body)
                        if not ok:
                            self.notes.append(f"attachment {att.name!r}: CRC mismatch")
                        self.attachments.append(att)
                except (BagError, struct.error, UnicodeDecodeError, ValueError) as exc:
                    if not self._footer_ok:
                        cut = f"a damaged record (opcode 0x{op:02x}) at byte {pos}: {exc}"
                        break
                    raise BagError(f"{str(self.mcap_path)!r}: damaged record (opcode 0x{op:02x}) "
                                   f"at byte {pos}: {exc}") from None
            pos += 9 + n
        if cut is not None:
            self.truncated = True
            self.notes.append(
                f"MCAP file is truncated (no footer): kept {total} complete messages in "
                f"{nchunks} chunks; dropped {size - pos} bytes from {cut}")
        elif not self._footer_ok:
            self.truncated = True
            self.notes.append(f"MCAP file is truncated: it ends without summary and footer after "
                              f"{total} messages in {nchunks} chunks (no record was cut)")
        self._stats = _Stats(total, start or 0, end or 0, counts)

    def _finish(self):
        stats = self._stats
        self.message_count = stats.message_count
        self.start_ns = stats.start if stats.message_count else None
        self.end_ns = stats.end if stats.message_count else None
        self.schemas = {s.name: s.data.decode("utf-8", "replace") for s in self.schemas_by_id.values()}
        topics = {}
        for c in sorted(self.channels.values(), key=lambda c: c.id):
            schema = self.schemas_by_id.get(c.schema_id)
            try:
                q = _qos.load_profiles(c.metadata.get("offered_qos_profiles", ""),
                                       f"topic {c.topic}: offered_qos_profiles")
            except BagError as exc:
                self.notes.append(str(exc))
                q = []
            topics[c.topic] = TopicInfo(c.topic, schema.name if schema else "",
                                        stats.counts.get(c.id, 0), q,
                                        c.metadata.get("topic_type_hash", ""))
        self.topics: dict[str, TopicInfo] = topics
        self._topic_of = {c.id: c.topic for c in self.channels.values()}
        if self.bag_metadata is not None:
            want = self.bag_metadata.get("message_count")
            if want != self.message_count:
                self.notes.append(f"metadata.yaml says {want} messages, the MCAP holds "
                                  f"{self.message_count}")

    # ------------------------------------------------------------- messages
    def messages(self, topics=None) -> Iterator[tuple[str, int, int, bytes]]:
        """Yield ``(topic, log_time_ns, publish_time_ns, data)`` in file order."""
        for topic, log, pub, _, data in self.records(topics):
            yield topic, log, pub, data

    def records(self, topics=None) -> Iterator[tuple[str, int, int, int, bytes]]:
        """Like ``messages()`` with the MCAP sequence number:
        ``(topic, log_time_ns, publish_time_ns, sequence, data)``."""
        if isinstance(topics, str):
            topics = [topics]
        if topics is None:
            want = None
        else:
            unknown = [t for t in topics if t not in self.topics]
            if unknown:
                raise BagError(f"topics {unknown} are not in the bag; it has {sorted(self.topics)}")
            want = {c.id for c in self.channels.values() if c.topic in set(topics)}
        topic_of = self._topic_of
        for kind, off, length, chans in self._units:
            if want is not None and chans and not (chans & want):
                continue
            rec = self._read(off, length)
            if len(rec) < length:
                raise BagError(f"{str(self.mcap_path)!r} changed while reading (short read at {off})")
            if kind == "msg":
                ch, seq, log, pub = _MSG.unpack_from(rec, 9)
                if want is None or ch in want:
                    yield topic_of.get(ch, ""), log, pub, seq, rec[9 + 22:]
                continue
            try:
                records = _chunk_records(memoryview(rec)[9:])
            except BagError as exc:   # flipped bytes: CRC, zstd or lz4 frame, sizes
                raise BagDamaged(f"{str(self.mcap_path)!r}: the chunk at byte {off} is damaged "
                                 f"({exc}); nothing from it on was read") from None
            pos, n = 0, len(records)
            unpack_q, unpack_msg = _Q.unpack_from, _MSG.unpack_from
            while pos < n:
                op = records[pos]
                (ln,) = unpack_q(records, pos + 1)
                if op == OP_MESSAGE:
                    ch, seq, log, pub = unpack_msg(records, pos + 9)
                    if want is None or ch in want:
                        yield topic_of.get(ch, ""), log, pub, seq, records[pos + 31:pos + 9 + ln]
                pos += 9 + ln

    def decoded(self, topics=None):
        """Like ``messages()`` with the data deserialised: ``(topic, log, pub, msg)``."""
        types = {name: t.type for name, t in self.topics.items()}
        for topic, log, pub, data in self.messages(topics):
            yield topic, log, pub, deserialize(types[topic], data)

    def close(self):
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _walk_chunk(records):
    """(opcode, parsed) for the messages, schemas and channels of a chunk."""
    pos, n = 0, len(records)
    while pos < n:
        op = records[pos]
        (ln,) = _Q.unpack_from(records, pos + 1)
        if pos + 9 + ln > n:
            raise BagError("chunk record overruns the chunk")
        if op == OP_MESSAGE:
            ch, _, log, _ = _MSG.unpack_from(records, pos + 9)
            yield op, (ch, log)
        elif op == OP_SCHEMA:
            yield op, _parse_schema(memoryview(records)[pos + 9:pos + 9 + ln])
        elif op == OP_CHANNEL:
            yield op, _parse_channel(memoryview(records)[pos + 9:pos + 9 + ln])
        pos += 9 + ln


# ---------------------------------------------------------- deserialisation
@functools.lru_cache(maxsize=None)
def message_class(type_str: str):
    """The rclpy message class of ``'pkg/msg/Type'``, resolved only among the
    installed interface packages (``installed_message``): a bag's type string
    never imports an arbitrary module (``this/msg/X`` would run ``import this``)."""
    try:
        pkg, name = split_type(type_str)
    except BagError as exc:
        raise BagError(f"unknown message type {type_str!r}: {exc}") from None
    return import_message(pkg, name, type_str)


def deserialize(type_str: str, data: bytes):
    """CDR bytes -> rclpy message of ``type_str``."""
    from rclpy.serialization import deserialize_message
    cls = message_class(type_str)
    try:
        return deserialize_message(bytes(data), cls)
    except Exception as exc:
        raise BagError(f"cannot deserialise {len(data)} bytes as {type_str}: {exc}") from None


def read_topic(bag, topic: str):
    """``(log_times ndarray[int64], [msgs])`` of one topic, sorted by log time.

    ``bag``: a BagReader or a bag path.
    """
    import numpy as np
    own = not isinstance(bag, BagReader)
    reader = BagReader(bag) if own else bag
    try:
        if topic not in reader.topics:
            raise BagError(f"topic {topic!r} is not in the bag; it has {sorted(reader.topics)}")
        type_str = reader.topics[topic].type
        cls = message_class(type_str)
        from rclpy.serialization import deserialize_message
        times, msgs = [], []
        for _, log, _, data in reader.messages([topic]):
            times.append(log)
            msgs.append(deserialize_message(data, cls))
    finally:
        if own:
            reader.close()
    t = np.asarray(times, dtype=np.int64)
    order = np.argsort(t, kind="stable")
    if len(order) and np.any(order != np.arange(len(order))):
        msgs = [msgs[i] for i in order]
        t = t[order]
    return t, msgs
