"""Rewriting a real netsim log message by message: the tampered-log corpus and the payload fuzz."""

from __future__ import annotations

from pathlib import Path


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
