"""Rewriting a real netsim log message by message (the tampered-log corpus and the payload fuzz);
reading a Foxglove point cloud."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np


def rewrite_log(src: Path, dst: Path, tamper) -> None:
    """Copy a log record by record (valid CRCs, a valid MCAP file), letting ``tamper`` change
    the metadata or one message's JSON."""
    import json as _json

    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with open(src, "rb") as f:
        reader = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = list(reader.iter_attachments())
        with open(dst, "wb") as out:
            w = Writer(out, compression=CompressionType.ZSTD)
            w.start(profile="netsim", library="test")
            tamper(meta=meta["netsim"])
            w.add_metadata("netsim", meta["netsim"])
            for a in attachments:
                w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
            channels: dict[int, int] = {}
            seen: dict[str, int] = {}
            for schema, channel, message in reader.iter_messages():
                if channel.id not in channels:
                    sid = w.register_schema(schema.name, schema.encoding, schema.data)
                    channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding, sid)
                i = seen.get(channel.topic, 0)
                seen[channel.topic] = i + 1
                msg = _json.loads(message.data)
                msg = tamper(topic_=channel.topic, index_=i, msg=msg)
                w.add_message(
                    channels[channel.id], message.log_time, _json.dumps(msg).encode(), message.publish_time
                )
            w.finish()


def same_record(a, b) -> bool:
    """Equal records: the same type and every field equal (arrays by value and dtype)."""
    if type(a) is not type(b):
        return False
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            if not (isinstance(y, np.ndarray) and x.dtype == y.dtype and np.array_equal(x, y)):
                return False
        elif isinstance(x, tuple) and x and isinstance(x[0], np.ndarray):
            if len(x) != len(y) or not all(np.array_equal(p, q) for p, q in zip(x, y, strict=True)):
                return False
        elif x != y:
            return False
    return True


def streamed_agrees(path: Path) -> None:
    """Reading ``path`` streamed gives what reading it whole gives: the same one-line error, or
    the same records and the same incomplete-log flag."""
    from netsim.log import LogFormatError, open_log

    def read(stream: bool):
        try:
            run = open_log(path, stream=stream)
            return run, list(run.records()), None
        except LogFormatError as exc:
            return None, [], str(exc)

    whole, want, err = read(False)
    streamed, got, err_streamed = read(True)
    assert err_streamed == err
    if whole is not None and streamed is not None:
        assert streamed.truncated == whole.truncated and not streamed.loaded
        assert len(got) == len(want) and all(same_record(a, b) for a, b in zip(got, want, strict=True))


def cloud_points(msg: dict) -> np.ndarray:
    """The points of a ``foxglove.PointCloud`` (JSON, bytes in base64), read by the message's
    own field list and stride (Foxglove's NumericType: UINT8 1, UINT32 5, FLOAT32 7), not by
    netsim's dtype."""
    import base64

    formats = {1: "u1", 5: "<u4", 7: "<f4"}
    dtype = np.dtype(
        {
            "names": [f["name"] for f in msg["fields"]],
            "formats": [formats[f["type"]] for f in msg["fields"]],
            "offsets": [f["offset"] for f in msg["fields"]],
            "itemsize": msg["point_stride"],
        }
    )
    return np.frombuffer(base64.b64decode(msg["data"]), dtype=dtype)
