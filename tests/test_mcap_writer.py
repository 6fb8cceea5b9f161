"""The toolkit's MCAP writer writes, byte for byte, the file mcap's own writer writes."""

import io

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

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
