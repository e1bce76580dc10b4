"""Reading rtctl MCAP logs, including logs whose writer was killed before finishing.

One sequential pass over the file's records (``mcap.stream_reader.StreamReader`` with
``emit_chunks=True``, the record reader under ``NonSeekingReader``) collects metadata, schemas,
channels and every chunk, so a file without a summary or footer is read exactly like a finished
one up to its last complete chunk. Each chunk is decompressed, its CRC checked, and its Message
records located with a light scan of record headers; every fixed-size topic is then decoded at
once with a numpy structured dtype over the chunk bytes. Nothing from the file is ever
unpickled or evaluated: metadata and /events are JSON, topics are fixed binary layouts.

A file is ``recovered`` when the pass ended before the footer (EndOfFile, a CRC mismatch, a
short or undecodable record): everything before the failing record is kept and
``recovered_note`` says what stopped the pass.
"""

from __future__ import annotations

import json
import struct
import zlib
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from rtctl.errors import LogFormatError
from rtctl.record import TOPIC_EVENTS, RecordLayout, Topic
from rtctl.recorder.writer import cdr_dtype

SUPPORTED_SCHEMA_VERSIONS = (1,)
MCAP_MAGIC = b"\x89MCAP0\r\n"
_MSG_HDR = struct.Struct("<HIQQ")  # channel id, sequence, log_time, publish_time
_REC_HDR = struct.Struct("<BQ")  # opcode, record length


@dataclass
class LogData:
    """A decoded rtctl log."""

    path: str
    metadata: dict[str, dict[str, str]]
    layout: RecordLayout
    schema_version: int
    topics: dict[str, np.ndarray]  # topic -> structured array (Topic.dtype(), one row per tick)
    events: list[dict]  # /events JSON objects in file order
    recovered: bool  # the file had no valid footer; read up to the last complete chunk
    recovered_note: str  # why the pass stopped early ("" when not recovered)
    start_ns: int  # first message log_time, ns since the Unix epoch (0 if no messages)
    end_ns: int  # last message log_time, ns since the Unix epoch (0 if no messages)
    counts: dict[str, int]  # messages per topic (every channel in the file, /events included)
    schema_names: dict[str, str] = field(default_factory=dict)  # topic -> schema name

    @property
    def time_span_ns(self) -> int:
        """Last minus first message log_time, ns."""
        return self.end_ns - self.start_ns


@dataclass
class _Scan:
    """Raw result of one pass over a file."""

    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    # channel id -> list of (chunk bytes, int64 array of message *body* offsets, body length)
    parts: dict[int, list[tuple[bytes, np.ndarray, int]]] = field(default_factory=dict)
    raw: list[tuple[int, int, int, int, bytes]] = field(default_factory=list)  # keep_raw only
    complete: bool = False
    note: str = ""
    chunks: int = 0


def _open_checked(path: str | Path) -> Any:
    p = Path(path)
    try:
        fh = p.open("rb")
    except OSError as err:
        raise LogFormatError(f"{p}: cannot open log file ({err.strerror})") from err
    head = fh.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        fh.close()
        raise LogFormatError(f"{p}: not an MCAP file (bad magic {head[:8]!r})")
    fh.seek(0)
    return fh


def _chunk_bytes(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        import zstandard

        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = bytes(chunk.data)
    else:
        raise McapError(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise McapError(f"chunk size {len(data)} != declared {chunk.uncompressed_size}")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise McapError("chunk CRC mismatch")
    return data


def _scan_chunk(scan: _Scan, data: bytes, keep_raw: bool) -> None:
    """Register the chunk's schemas/channels and locate its messages per channel."""
    offs: dict[int, list[int]] = {}
    lens: dict[int, int] = {}
    pos, n = 0, len(data)
    unpack_rec = _REC_HDR.unpack_from
    unpack_msg = _MSG_HDR.unpack_from
    msg_op = int(Opcode.MESSAGE)
    while pos < n:
        if pos + 9 > n:
            raise McapError("chunk ends inside a record header")
        op, ln = unpack_rec(data, pos)
        body = pos + 9
        end = body + ln
        if end > n:
            raise McapError("chunk record runs past the chunk end")
        if op == msg_op:
            ch = int.from_bytes(data[body : body + 2], "little")
            lst = offs.get(ch)
            if lst is None:
                offs[ch] = lst = []
                lens[ch] = ln
            elif lens[ch] != ln:
                lens[ch] = -1  # variable-length channel (e.g. JSON)
            lst.append(body)
            if keep_raw:
                c, seq, lt, pt = unpack_msg(data, body)
                scan.raw.append((c, seq, lt, pt, data[body + 22 : end]))
        elif op in (Opcode.SCHEMA, Opcode.CHANNEL):
            s = ReadDataStream(BytesIO(data[body:end]))
            if op == Opcode.SCHEMA:
                rec = Schema.read(s)
                scan.schemas[rec.id] = rec
            else:
                crec = Channel.read(s)
                scan.channels[crec.id] = crec
        pos = end
    for ch, lst in offs.items():
        if ch not in scan.channels:
            raise McapError(f"message on unknown channel id {ch}")
        scan.parts.setdefault(ch, []).append((data, np.asarray(lst, dtype=np.int64), lens[ch]))


def _scan(path: str | Path, keep_raw: bool = False) -> _Scan:
    scan = _Scan()
    with _open_checked(path) as fh:
        reader = StreamReader(fh, emit_chunks=True, record_size_limit=1 << 32)
        try:
            for rec in reader.records:
                if isinstance(rec, Chunk):
                    data = _chunk_bytes(rec)
                    _scan_chunk(scan, data, keep_raw)
                    scan.chunks += 1
                elif isinstance(rec, Metadata):
                    scan.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Schema):
                    scan.schemas.setdefault(rec.id, rec)
                elif isinstance(rec, Channel):
                    scan.channels.setdefault(rec.id, rec)
                elif isinstance(rec, Footer):
                    scan.complete = True
        except Exception as err:  # EndOfFile, CRC, struct, decompression: stop at this record
            scan.note = (
                f"file ends or is damaged after {scan.chunks} complete chunk(s): "
                f"{type(err).__name__}: {err}".rstrip(": ")
            )
    if not scan.complete and not scan.note:
        scan.note = f"no footer after {scan.chunks} chunk(s)"
    return scan


def _gather(parts: list[tuple[bytes, np.ndarray, int]], dtype: np.dtype, what: str) -> np.ndarray:
    """Decode fixed-length message bodies of one channel into one structured array."""
    body = np.dtype(
        {
            "names": ["_ch", "_seq", "_lt", "_pt", "_payload"],
            "formats": ["<u2", "<u4", "<u8", "<u8", (np.void, dtype.itemsize)],
        }
    )
    out = []
    for data, offsets, ln in parts:
        if ln != 22 + dtype.itemsize:
            raise LogFormatError(
                f"{what}: message length {ln - 22 if ln >= 0 else 'varies'} bytes, "
                f"the layout expects {dtype.itemsize}"
            )
        buf = np.frombuffer(data, dtype=np.uint8)
        idx = offsets[:, None] + np.arange(body.itemsize, dtype=np.int64)[None, :]
        out.append(buf[idx].reshape(-1).view(body))
    if not out:
        return np.empty(0, dtype=body)
    return np.concatenate(out)


def _layout_from_metadata(scan: _Scan, path: str | Path) -> tuple[RecordLayout, int]:
    rt = scan.metadata.get("rtctl")
    if rt is None:
        raise LogFormatError(
            f"{path}: an MCAP file but not an rtctl log (no 'rtctl' metadata record)"
        )
    try:
        version = int(rt["schema_version"])
    except (KeyError, ValueError) as err:
        raise LogFormatError(f"{path}: rtctl metadata has no valid schema_version") from err
    if version not in SUPPORTED_SCHEMA_VERSIONS:
        raise LogFormatError(
            f"{path}: rtctl log schema version {version} is not supported "
            f"(this rtctl reads {', '.join(map(str, SUPPORTED_SCHEMA_VERSIONS))})"
        )
    try:
        layout = RecordLayout.from_dict(json.loads(rt["layout"]))
        layout.topics  # noqa: B018  (validates the signal names)
    except (KeyError, ValueError, TypeError) as err:
        raise LogFormatError(f"{path}: rtctl metadata has no valid record layout ({err})") from err
    return layout, version


def _topic_of(scan: _Scan) -> dict[int, str]:
    return {cid: c.topic for cid, c in scan.channels.items()}


def read_log(path: str | Path) -> LogData:
    """Read an rtctl MCAP log (finished or cut short) into numpy arrays.

    Raises LogFormatError for a file that is not MCAP, an MCAP file without rtctl metadata, an
    unsupported schema version, or a truncated file with nothing recoverable.
    """
    scan = _scan(path)
    _check_recoverable(scan, path)
    layout, version = _layout_from_metadata(scan, path)
    decoded = layout.topics + ((layout.frame_topic,) if layout.frame_topic else ())
    by_topic: dict[str, Topic] = {t.name: t for t in decoded}
    topics: dict[str, np.ndarray] = {t.name: np.empty(0, dtype=t.dtype()) for t in decoded}
    events: list[dict] = []
    counts: dict[str, int] = {t.name: 0 for t in layout.topics}
    counts[TOPIC_EVENTS] = 0
    schema_names: dict[str, str] = {}
    t0, t1 = None, None
    for cid, parts in scan.parts.items():
        ch = scan.channels[cid]
        sch = scan.schemas.get(ch.schema_id)
        schema_names[ch.topic] = sch.name if sch is not None else ""
        topic = by_topic.get(ch.topic)
        if topic is not None:
            if sch is not None and sch.name != topic.schema_name:
                raise LogFormatError(
                    f"{path}: topic {ch.topic} has schema {sch.name!r}, "
                    f"the layout says {topic.schema_name!r}"
                )
            msgs = _gather(parts, cdr_dtype(topic), f"{path}: {ch.topic}")
            payload = msgs["_payload"].copy().view(cdr_dtype(topic))
            arr = np.empty(payload.shape[0], dtype=topic.dtype())
            for n in arr.dtype.names or ():
                arr[n] = payload[n]
            topics[ch.topic] = arr
            lt = msgs["_lt"]
        else:
            lt_list = []
            for data, offsets, _ in parts:
                for off in offsets.tolist():
                    _, _, lt_i, _ = _MSG_HDR.unpack_from(data, off)
                    lt_list.append(lt_i)
                    if ch.topic == TOPIC_EVENTS:
                        ln = _REC_HDR.unpack_from(data, off - 9)[1]
                        try:
                            events.append(json.loads(data[off + 22 : off + ln]))
                        except (ValueError, UnicodeDecodeError) as err:
                            raise LogFormatError(
                                f"{path}: an /events message is not valid JSON ({err})"
                            ) from err
            lt = np.asarray(lt_list, dtype=np.uint64)
        counts[ch.topic] = counts.get(ch.topic, 0) + int(lt.shape[0])
        if lt.shape[0]:
            lo, hi = int(lt.min()), int(lt.max())
            t0 = lo if t0 is None else min(t0, lo)
            t1 = hi if t1 is None else max(t1, hi)
    for t in layout.topics:
        schema_names.setdefault(t.name, t.schema_name)
    return LogData(
        path=str(path),
        metadata=scan.metadata,
        layout=layout,
        schema_version=version,
        topics=topics,
        events=events,
        recovered=not scan.complete,
        recovered_note="" if scan.complete else scan.note,
        start_ns=t0 or 0,
        end_ns=t1 or 0,
        counts=counts,
        schema_names=schema_names,
    )


def _check_recoverable(scan: _Scan, path: str | Path) -> None:
    if not scan.complete and not scan.parts:
        raise LogFormatError(
            f"{path}: truncated MCAP file with nothing recoverable (no complete chunk; {scan.note})"
        )


def log_info(path: str | Path) -> dict[str, Any]:
    """A summary of a log for ``rtctl log info``: topics, counts, time span, drops, recovery.

    Keys: path, schema_version, law, topics ({topic: {"messages", "schema"}}), start_ns,
    end_ns, time_span_ns, duration_s, events, drops ({"events", "dropped_logged", "writer"}),
    producer_died, recovered, recovered_note, metadata_keys.
    """
    log = read_log(path)
    drop_events = [e for e in log.events if e.get("event") == "log_drop"]
    dropped_logged = max((int(e.get("total", 0)) for e in drop_events), default=0)
    w = log.metadata.get("rtctl.writer", {})
    try:
        writer_dropped: int | None = int(w["dropped"])
    except (KeyError, ValueError):
        writer_dropped = None
    return {
        "path": str(path),
        "schema_version": log.schema_version,
        "law": log.layout.law,
        "topics": {
            t: {"messages": n, "schema": log.schema_names.get(t, "")}
            for t, n in sorted(log.counts.items())
        },
        "start_ns": log.start_ns,
        "end_ns": log.end_ns,
        "time_span_ns": log.time_span_ns,
        "duration_s": log.time_span_ns * 1e-9,
        "events": len(log.events),
        "drops": {
            "events": len(drop_events),
            "dropped_logged": dropped_logged,
            "writer": writer_dropped,
        },
        "producer_died": w.get("producer_died") == "true",
        "recovered": log.recovered,
        "recovered_note": log.recovered_note,
        "metadata_keys": sorted(log.metadata),
    }


def recover(src: str | Path, dst: str | Path, compression: str = "zstd") -> dict[str, Any]:
    """Rewrite every complete chunk's messages and all metadata of ``src`` into a valid MCAP
    file ``dst`` (with a summary and footer), plus metadata ``rtctl.recovered``.

    Returns {"messages": {topic: n}, "metadata": n, "chunks": n, "recovered": bool, "note": str}.
    Raises LogFormatError if ``src`` is not MCAP or holds nothing recoverable.
    """
    scan = _scan(src, keep_raw=True)
    _check_recoverable(scan, src)
    if Path(src).resolve() == Path(dst).resolve():
        raise LogFormatError(f"{dst}: recover() needs a destination different from the source")
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    counts: dict[str, int] = {}
    with open(dst, "wb") as fh:
        w = Writer(fh, compression=comp[compression])
        w.start(profile="", library="rtctl recover")
        schema_map: dict[int, int] = {}
        for sid, s in sorted(scan.schemas.items()):
            schema_map[sid] = w.register_schema(s.name, s.encoding, s.data)
        chan_map: dict[int, int] = {}
        topic_of = _topic_of(scan)
        for cid, c in sorted(scan.channels.items()):
            chan_map[cid] = w.register_channel(
                c.topic, c.message_encoding, schema_map.get(c.schema_id, 0), dict(c.metadata)
            )
            counts[c.topic] = 0
        for name, d in scan.metadata.items():
            w.add_metadata(name, d)
        for cid, seq, lt, pt, data in scan.raw:
            w.add_message(chan_map[cid], lt, data, pt, seq)
            counts[topic_of[cid]] += 1
        w.add_metadata(
            "rtctl.recovered",
            {"source": str(src), "note": scan.note if not scan.complete else "source was valid"},
        )
        w.finish()
    return {
        "messages": counts,
        "metadata": len(scan.metadata),
        "chunks": scan.chunks,
        "recovered": not scan.complete,
        "note": scan.note if not scan.complete else "",
    }
