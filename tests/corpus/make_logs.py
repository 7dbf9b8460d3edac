"""Write the corpus's damaged logs, ``tests/corpus/logs/*.mcap``, from one fresh run.

Run it again when the log format changes (the corpus then fails with "older format"):

    python tests/corpus/make_logs.py

Every file is a real MCAP file written by the ``mcap`` package; the tampered ones keep valid
CRCs, so only netsim's own checks can refuse them. The run is ``scenarios/ok.toml`` of the
corpus (6 s, seed 1), so the files are small and the same on every machine.
"""

from __future__ import annotations

import random
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from log_helpers import rewrite_log  # noqa: E402


def _at(topic: str, index: int, change):
    """A tamper that changes message ``index`` of ``topic``."""

    def tamper(meta=None, topic_=None, index_=None, msg=None):
        return change(msg) if msg is not None and (topic_, index_) == (topic, index) else msg

    return tamper


def _seed(value: str):
    def tamper(meta=None, topic_=None, index_=None, msg=None):
        if meta is not None:
            meta["seed"] = value
        return msg

    return tamper


TAMPERED = {
    "metrics-empty-object": _at("/metrics", 2, lambda m: {}),
    "null-field": _at("/ue/state", 3, lambda m: {**m, "x": None}),
    "negative-user-id": _at("/link/state", 2, lambda m: {**m, "ue": [-5] * len(m["ue"])}),
    "user-id-3e9": _at("/link/state", 2, lambda m: {**m, "ue": [3_000_000_000] * len(m["ue"])}),
    "ragged-arrays": _at("/ue/state", 1, lambda m: {**m, "x": m["x"][:-1]}),
    "string-time": _at("/uav/state", 1, lambda m: {**m, "time_ns": "1000"}),
    "strings-for-numbers": _at("/link/state", 2, lambda m: {**m, "snr_db": ["x"] * len(m["snr_db"])}),
    "seed-abc": _seed("abc"),
}


def _chunk_bomb(clean: bytes) -> bytes:
    """The first chunk declares 1 GiB uncompressed (a zstd bomb's claim; CRCs untouched)."""
    blob = bytearray(clean)
    at = 8  # after the magic: walk the records (opcode, u64 length) to the first chunk (0x06)
    while blob[at] != 0x06:
        at += 9 + struct.unpack_from("<Q", blob, at + 1)[0]
    struct.pack_into("<Q", blob, at + 9 + 16, 1 << 30)  # after the chunk's start and end times
    return bytes(blob)


def _foreign(path: Path) -> None:
    """A valid MCAP file that is not a netsim log (another profile, no metadata)."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros1", library="corpus")
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/x", "json", sid)
        w.add_message(cid, log_time=0, publish_time=0, data=b"{}")
        w.finish()


def main() -> None:
    out = HERE / "logs"
    out.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        clean = Path(tmp) / "clean.mcap"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "netsim",
                "run",
                str(HERE / "scenarios" / "ok.toml"),
                "-q",
                "--out",
                str(clean),
            ],
            check=True,
            stdin=subprocess.DEVNULL,
        )
        for name, tamper in TAMPERED.items():
            rewrite_log(clean, out / f"{name}.mcap", tamper)
        data = clean.read_bytes()
    (out / "clean.mcap").write_bytes(data)
    (out / "chunk-declares-1GiB.mcap").write_bytes(_chunk_bomb(data))
    (out / "half-header.mcap").write_bytes(data[:20])
    (out / "truncated.mcap").write_bytes(data[: len(data) // 2])
    (out / "empty.mcap").write_bytes(b"")
    (out / "garbage.mcap").write_bytes(random.Random(1).randbytes(5000))
    _foreign(out / "foreign.mcap")


if __name__ == "__main__":
    main()
