"""An MCAP writer for many small messages: the records packed with struct, a few µs a message, or
a block of messages of one size laid out by numpy at once.

It writes what mcap's own ``mcap.writer.Writer`` writes with its defaults
(the format at https://mcap.dev/spec): chunks of about 1 MiB, compressed
with lz4 or zstd, each followed by its message indexes; schemas and
channels in the chunk where they are first used and again in the summary;
statistics, chunk and metadata indexes and summary offsets; the summary's
CRC. mcap's writer builds a dataclass and calls a dozen methods for every
message, about 9 µs each: most of the time a demonstration or a session
takes to write, where the messages themselves are encoded by numpy in a
fraction of it. The files are read back by mcap's reader in the tests.
"""

from __future__ import annotations

import functools
import struct
import zlib
from collections import defaultdict

import numpy as np

MAGIC = b"\x89MCAP0\r\n"
CHUNK_BYTES = 1024 * 1024  # as mcap's writer: a chunk is closed once it passes this

HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX = range(1, 9)
STATISTICS, METADATA, METADATA_INDEX, SUMMARY_OFFSET, DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F
ATTACHMENT_INDEX = 0x0A
_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log and publish time
_RECORD = struct.Struct("<BQ")


def _string(text: str) -> bytes:
    data = text.encode()
    return struct.pack("<I", len(data)) + data


def _string_map(values: dict[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in values.items())
    return struct.pack("<I", len(body)) + body


@functools.lru_cache(maxsize=16)
def _run_dtype(size: int) -> np.dtype:
    """A message record of ``size`` data bytes, packed as _MESSAGE lays out its header."""
    return np.dtype(
        [
            ("opcode", "u1"),
            ("length", "<u8"),
            ("channel", "<u2"),
            ("sequence", "<u4"),
            ("log_time", "<u8"),
            ("publish_time", "<u8"),
            ("data", "u1", (size,)),
        ]
    )


def _record(opcode: int, content: bytes) -> bytes:
    return _RECORD.pack(opcode, len(content)) + content


def _compressor(compression: str):
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.compress
    if compression == "zstd":
        import zstandard

        return zstandard.compress
    if compression == "":
        return bytes
    raise ValueError(f"compression must be 'lz4', 'zstd' or '', got {compression!r}")


class McapWriter:
    """Write an MCAP file to a binary stream: ``start``, register schemas and channels, add
    messages and metadata, ``finish`` (the stream stays open)."""

    def __init__(self, stream, compression: str = "lz4", chunk_bytes: int = CHUNK_BYTES) -> None:
        self._stream = stream
        self._compress = _compressor(compression)
        self._compression = compression
        self._chunk_bytes = chunk_bytes
        self._offset = 0  # bytes written to the stream
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: defaultdict[int, int] = defaultdict(int)  # messages per channel
        self._first = self._last = 0  # log times over the file
        self._metadata = 0
        self._new_chunk()

    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._offset += len(data)

    def _new_chunk(self) -> None:
        self._chunk = bytearray()
        self._index: defaultdict[int, list[int]] = defaultdict(list)  # log time, offset, ...
        self._chunk_first = self._chunk_last = 0
        self._in_chunk = 0

    def start(self, profile: str = "", library: str = "") -> None:
        self._write(MAGIC + _record(HEADER, _string(profile) + _string(library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = len(self._schemas) + 1
        content = struct.pack("<H", schema_id) + _string(name) + _string(encoding)
        record = _record(SCHEMA, content + struct.pack("<I", len(data)) + data)
        self._schemas.append(record)
        self._chunk += record
        return schema_id

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        channel_id = len(self._channels) + 1
        content = struct.pack("<HH", channel_id, schema_id) + _string(topic)
        record = _record(CHANNEL, content + _string(message_encoding) + _string_map(metadata))
        self._channels.append(record)
        self._chunk += record
        return channel_id

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        chunk = self._chunk
        self._index[channel_id] += (log_time, len(chunk))
        chunk += _MESSAGE.pack(
            MESSAGE, 22 + len(data), channel_id, sequence, log_time, publish_time
        )
        chunk += data
        self._counts[channel_id] += 1
        self._in_chunk += 1
        if self._in_chunk == 1:
            self._chunk_first = self._chunk_last = log_time
        elif log_time < self._chunk_first:
            self._chunk_first = log_time
        elif log_time > self._chunk_last:
            self._chunk_last = log_time
        if len(chunk) > self._chunk_bytes:
            self._finish_chunk()

    def add_messages(self, channel_id: int, log_times: np.ndarray, data: np.ndarray) -> None:
        """Messages of one channel and one size at once, as ``add_message`` would write them one by
        one (publish time = log time, sequence 0): data (n, size) bytes, log_times (n,) ns.

        The records are laid out by numpy, a chunk's worth at a time: a recording's thousand
        marker frames in a fraction of a millisecond instead of several."""
        n, size = data.shape
        record = np.zeros(n, dtype=_run_dtype(size))
        record["opcode"], record["length"], record["channel"] = MESSAGE, 22 + size, channel_id
        record["log_time"] = record["publish_time"] = log_times
        record["data"] = data
        width, at = record.dtype.itemsize, 0
        while at < n:
            # add_message closes a chunk after the first message that takes it past chunk_bytes (a
            # chunk's schemas and channels may have done so already: then after one)
            room = self._chunk_bytes - len(self._chunk)
            take = min(n - at, max(room // width + 1, 1))
            part = record[at : at + take]
            times = part["log_time"]
            offsets = len(self._chunk) + width * np.arange(take, dtype=np.uint64)
            self._index[channel_id] += np.column_stack([times, offsets]).ravel().tolist()
            self._chunk += part.tobytes()
            low, high = int(times.min()), int(times.max())
            if not self._in_chunk:
                self._chunk_first, self._chunk_last = low, high
            else:
                self._chunk_first = min(self._chunk_first, low)
                self._chunk_last = max(self._chunk_last, high)
            self._counts[channel_id] += take
            self._in_chunk += take
            at += take
            if len(self._chunk) > self._chunk_bytes:
                self._finish_chunk()

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        """Written at once, ahead of the chunk being filled (as mcap's writer does)."""
        record = _record(METADATA, _string(name) + _string_map(values))
        self._metadata_indexes.append(
            _record(METADATA_INDEX, struct.pack("<QQ", self._offset, len(record)) + _string(name))
        )
        self._write(record)
        self._metadata += 1

    def _finish_chunk(self) -> None:
        if not self._in_chunk:  # schemas and channels wait for a message, as mcap's writer's do
            return
        raw = bytes(self._chunk)
        packed = self._compress(raw)
        first, last = self._chunk_first, self._chunk_last
        head = struct.pack("<QQQI", first, last, len(raw), zlib.crc32(raw))
        head += _string(self._compression) + struct.pack("<Q", len(packed))
        chunk = _RECORD.pack(CHUNK, len(head) + len(packed)) + head  # the data follows
        start = self._offset
        self._write(chunk)
        self._write(packed)
        length = len(chunk) + len(packed)
        indexes_start, offsets = self._offset, []
        for channel_id, entries in self._index.items():
            offsets.append(struct.pack("<HQ", channel_id, self._offset))
            body = struct.pack(f"<HI{len(entries)}Q", channel_id, 8 * len(entries), *entries)
            self._write(_record(MESSAGE_INDEX, body))
        index = struct.pack("<QQQQI", first, last, start, length, 10 * len(offsets))
        index += b"".join(offsets) + struct.pack("<Q", self._offset - indexes_start)
        index += _string(self._compression) + struct.pack("<QQ", len(packed), len(raw))
        self._first = min(self._first, first) if self._chunk_indexes else first
        self._last = max(self._last, last)
        self._chunk_indexes.append(_record(CHUNK_INDEX, index))
        self._new_chunk()

    def finish(self) -> None:
        self._finish_chunk()
        self._write(_record(DATA_END, struct.pack("<I", 0)))
        summary_start = self._offset
        counts = b"".join(struct.pack("<HQ", c, n) for c, n in self._counts.items())
        statistics = struct.pack(
            "<QHIIIIQQI",
            sum(self._counts.values()),
            len(self._schemas),
            len(self._channels),
            0,  # attachments
            self._metadata,
            len(self._chunk_indexes),
            self._first,
            self._last,
            len(counts),
        )
        groups = (
            (SCHEMA, b"".join(self._schemas)),
            (CHANNEL, b"".join(self._channels)),
            (STATISTICS, _record(STATISTICS, statistics + counts)),
            (CHUNK_INDEX, b"".join(self._chunk_indexes)),
            (ATTACHMENT_INDEX, b""),
            (METADATA_INDEX, b"".join(self._metadata_indexes)),
        )
        summary, offsets, at = bytearray(), bytearray(), summary_start
        for opcode, group in groups:
            summary += group
            offsets += _record(SUMMARY_OFFSET, struct.pack("<BQQ", opcode, at, len(group)))
            at += len(group)
        summary += offsets
        footer_head = struct.pack("<BQQQ", FOOTER, 20, summary_start, at)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._write(bytes(summary) + footer_head + struct.pack("<I", crc) + MAGIC)
