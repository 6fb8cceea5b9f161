"""The toolkit's MCAP writer writes, byte for byte, the file mcap's own writer writes."""

import io

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from ingest import ros2
from ingest._mcap_writer import McapWriter

KINDS = {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD, "": CompressionType.NONE}


def _messages(seed: int, n: int):
    """(channel, log time, data): three channels, sizes from 0 to 2 kB, times out of order."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        size = int(rng.integers(0, 2048))
        log = int(1_000_000_000 + i * 10_000_000 + rng.integers(-30_000_000, 30_000_000))
        yield int(rng.integers(1, 4)), log, rng.integers(0, 256, size, dtype=np.uint8).tobytes()


def _write(writer, messages, with_metadata: bool) -> None:
    writer.start(profile="ros2", library="spiralkit")
    a = writer.register_schema(name="a/msg/A", encoding="ros2msg", data=b"float64 x")
    b = writer.register_schema(name="b/msg/B", encoding="ros2msg", data=b"")
    for topic, schema in (("/a", a), ("/b", b), ("/ä/ü", a)):
        writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=schema, metadata={"q": topic * 3}
        )
    for i, (channel, log, data) in enumerate(messages):
        writer.add_message(channel, log_time=log, data=data, publish_time=log + 5, sequence=i)
        if with_metadata and i in (3, 40):
            writer.add_metadata(f"m{i}", {"k": "v" * i, "é": "ß"})
    writer.finish()


@pytest.mark.parametrize("compression", ["lz4", "zstd", ""])
@pytest.mark.parametrize(("n", "chunk_bytes"), [(0, 1 << 20), (1, 1 << 20), (300, 20_000)])
def test_the_same_bytes_as_mcap_s_writer(compression, n, chunk_bytes):
    theirs, ours = io.BytesIO(), io.BytesIO()
    _write(
        Writer(theirs, chunk_size=chunk_bytes, compression=KINDS[compression]),
        _messages(n, n),
        with_metadata=n > 40,
    )
    _write(McapWriter(ours, compression, chunk_bytes), _messages(n, n), with_metadata=n > 40)
    assert ours.getvalue() == theirs.getvalue()
    ours.seek(0)
    reader = make_reader(ours)
    summary = reader.get_summary()
    assert summary.statistics.message_count == n
    if n == 300:
        assert len(summary.chunk_indexes) > 5  # chunks closed as they fill
    times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
    assert times == sorted(log for _, log, _ in _messages(n, n))


def _blocks(seed: int, n_blocks: int):
    """(channel, log times, data): blocks of one size each, on three channels, times rising."""
    rng = np.random.default_rng(seed)
    start = 1_000_000_000
    for _ in range(n_blocks):
        n, size = int(rng.integers(0, 40)), int(rng.integers(0, 300))
        times = start + np.cumsum(rng.integers(0, 3, n)) * 1_000_000
        start = int(times[-1]) if n else start
        yield int(rng.integers(1, 4)), times, rng.integers(0, 256, (n, size), dtype=np.uint8)


@pytest.mark.parametrize("chunk_bytes", [1 << 20, 2_000, 1])
def test_a_block_of_messages_is_written_as_its_messages_one_by_one(chunk_bytes):
    one_by_one, blocks = io.BytesIO(), io.BytesIO()
    for stream, by_block in ((one_by_one, False), (blocks, True)):
        writer = McapWriter(stream, "lz4", chunk_bytes)
        writer.start()
        schema = writer.register_schema(name="a/msg/A", encoding="ros2msg", data=b"")
        for topic in ("/a", "/b", "/c"):
            writer.register_channel(topic, "cdr", schema, {})
        for channel, times, data in _blocks(5, 30):
            if by_block:
                writer.add_messages(channel, times, data)
                continue
            for log, row in zip(times.tolist(), data, strict=True):
                writer.add_message(channel, log, row.tobytes(), publish_time=log)
        writer.finish()
    assert blocks.getvalue() == one_by_one.getvalue()
    blocks.seek(0)
    assert make_reader(blocks).get_summary().statistics.message_count > 300


def test_merged_blocks_are_the_file_their_messages_make_one_by_one():
    """add_blocks splits each block around the other streams' messages, ties to the earlier
    stream, as heapq.merge orders the messages add_merged writes."""
    rng = np.random.default_rng(11)

    def streams():
        out = []
        for s in range(3):
            blocks, start = [], 0
            for _ in range(int(rng.integers(0, 6))):
                n, size = int(rng.integers(0, 30)), int(rng.integers(1, 60))
                times = start + np.cumsum(rng.integers(0, 4, n)).astype(np.uint64)
                start = int(times[-1]) if n else start
                data = rng.integers(0, 256, (n, size), dtype=np.uint8)
                blocks.append((times, f"/s{s}", "std_msgs/msg/String", data))
            out.append(blocks)
        return out

    for _ in range(20):
        given = streams()
        merged, blocked = io.BytesIO(), io.BytesIO()
        writer = ros2.Ros2McapWriter(merged)
        writer.add_merged(
            *(
                iter(
                    (int(t), topic, kind, row.tobytes())
                    for times, topic, kind, data in blocks
                    for t, row in zip(times, data, strict=True)
                )
                for blocks in given
            )
        )
        writer.finish()
        writer = ros2.Ros2McapWriter(blocked)
        writer.add_blocks(*(iter(blocks) for blocks in given))
        writer.finish()
        assert blocked.getvalue() == merged.getvalue()
