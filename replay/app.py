"""``netsim replay``: save, serve or show a run's Rerun recording.

Viewers and servers are the ``rerun`` command of the rerun-sdk wheel, started
with ``--bind 127.0.0.1`` (the SDK's own servers listen on every interface) and
with a private config folder in which Rerun's usage analytics are disabled, so
nothing binds or connects beyond the loopback interface.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from netsim.errors import NetsimError, printable
from netsim.log.reader import open_log
from netsim.outputs import AtomicFile, free_name
from netsim.signals import Interrupted, acknowledge, critical, interruptible
from replay.convert import save_rrd


class ReplayError(NetsimError):
    """The viewer or the server cannot be started."""


class _Stop(BaseException):
    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def rerun_binary() -> str:
    local = Path(sys.executable).parent / "rerun"
    found = str(local) if local.exists() else shutil.which("rerun")
    if not found:
        raise ReplayError("the 'rerun' command of rerun-sdk is not on PATH")
    return found


def private_env() -> dict[str, str]:
    """An environment whose Rerun config lives in netsim's cache, with analytics disabled."""
    home = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "netsim" / "rerun"
    home.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "XDG_CONFIG_HOME": str(home / "config"), "XDG_DATA_HOME": str(home / "data")}
    marker = home / "analytics-disabled"
    if not marker.exists():
        subprocess.run(
            [rerun_binary(), "analytics", "disable"],
            env=env,
            capture_output=True,
            stdin=subprocess.DEVNULL,
            timeout=60,
            check=False,
        )
        marker.write_text("rerun analytics disable\n")
    return env


def replay_command(
    log: Path,
    save: Path | None,
    serve: bool,
    spawn: bool,
    port: int = 9876,
    web_port: int = 9090,
    force: bool = False,
) -> int:
    """Convert ``log`` and act on it; returns the exit code. The recording never replaces
    the log, nor an existing file unless ``force``; it appears under its name only when whole."""
    # streamed, a batch of ticks at a time; an incomplete log is replayed up to its last whole
    # chunk (a warning says so)
    run = open_log(log, stream=True)
    t0 = time.perf_counter()
    made: list[Path] = []  # the folder of ours a served or viewed recording is written into
    try:
        return _replay(run, log, save, serve, spawn, port, web_port, force, t0, made)
    finally:  # however it ends, unless handed to a viewer (it reads the recording from there)
        for scratch in made:
            shutil.rmtree(scratch, ignore_errors=True)


def _replay(
    run: Any,
    log: Path,
    save: Path | None,
    serve: bool,
    spawn: bool,
    port: int,
    web_port: int,
    force: bool,
    t0: float,
    made: list[Path],
) -> int:
    """:func:`replay_command`'s body; a scratch folder it makes is put in ``made`` (removed by
    the caller) as it is made, and taken out when a viewer takes it over."""
    scratch: Path | None = None
    target = save if save is not None else log.with_suffix(".rrd")
    out: AtomicFile | None = None
    try:
        with interruptible():
            # what is made here is named or removed below: a signal meanwhile waits until then
            with critical():
                if save is None and (serve or spawn or has_display()):
                    scratch = Path(tempfile.mkdtemp(prefix="netsim-replay-"))
                    made.append(scratch)
                    target = scratch / f"{log.stem}.rrd"
                elif save is None:  # beside the log, never over it nor over an earlier recording
                    beside = target if target.resolve() != log.resolve() else log.with_name(log.name + ".rrd")
                    target = free_name(beside)
                out = AtomicFile(target, [log], force=force, what="recording")
            save_rrd(run, out.partial)
            with critical():  # whole, so that the message below names the file that is there
                out.commit()
    except Interrupted as stop:
        acknowledge()
        if scratch is not None or out is None:  # nothing to name: in a folder of ours (it goes), or none
            if out is not None:
                out.abandon()
            print("netsim: interrupted", file=sys.stderr)
        elif out.committed:  # swallowed while writing, raised once the recording was whole
            print(f"netsim: interrupted; the recording is whole: {target}", file=sys.stderr)
        else:
            print(f"netsim: interrupted; the recording so far is in {out.abandon()}", file=sys.stderr)
        return stop.code
    except OSError as exc:
        if out is not None:
            out.abandon()
        raise ReplayError(f"{target}: cannot write the recording: {exc.strerror or exc}") from None
    except NetsimError:  # a malformed message, found as the log is streamed: no recording
        if out is not None:
            out.abandon().unlink(missing_ok=True)
        raise
    took = time.perf_counter() - t0
    if save is not None or not (serve or spawn or has_display()):
        if save is None:
            print("no display ($DISPLAY and $WAYLAND_DISPLAY are unset): saving instead of opening a viewer")
        print(f"wrote {target} in {took:.2f} s; open it with: rerun {target}")
    if serve:
        return _serve(target, port, web_port, scratch)
    if spawn or (save is None and has_display()):
        return _spawn(target, port, scratch, made)
    return 0


SPAWN_GRACE_S = 5.0  # a viewer that cannot open its window exits within about a second


def _spawn(target: Path, port: int, scratch: Path | None, made: list[Path]) -> int:
    """Start the native viewer and watch it for SPAWN_GRACE_S: one that exits by then (no
    display, no GPU) is a failure, exit 1 with its own reason in one line. Its gRPC server
    comes up before its window does, so an open port proves nothing."""
    cmd = [rerun_binary(), "--bind", "127.0.0.1", "--port", str(port), str(target)]
    errlog = tempfile.TemporaryFile()
    proc = subprocess.Popen(
        cmd,
        env=private_env(),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=errlog,
        start_new_session=True,
    )
    try:
        code = proc.wait(timeout=SPAWN_GRACE_S)
    except subprocess.TimeoutExpired:  # the viewer is up: the recording's folder is its now
        made.clear()
        print(f"opened the Rerun viewer on {target}")
        return 0
    errlog.seek(0)
    lines = [ln.strip() for ln in errlog.read().decode(errors="replace").splitlines() if ln.strip()]
    reason = next(
        (ln for ln in reversed(lines) if ln.startswith("Error")), lines[-1] if lines else "no message"
    )
    hint = "" if has_display() else " ($DISPLAY and $WAYLAND_DISPLAY are unset; try --serve or --save)"
    print(
        f"netsim: the Rerun viewer did not start (exit {code}): {printable(reason, 300)}{hint}",
        file=sys.stderr,
    )
    return 1


def _stop_group(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM the child's whole process group; SIGKILL what is left after 5 s."""
    for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            proc.poll()  # reap the group leader, so that a zombie does not count as alive
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.05)
    proc.wait(timeout=5)


# The server runs under a watchdog that leads the server's process group. The watchdog starts
# the server, exits with its exit code, and meanwhile blocks on a pipe whose only writer is
# netsim: when netsim ends, however it ends (SIGKILL included), the read returns and the
# watchdog stops the whole group and removes the served recording's folder.
WATCHDOG = """
import os, shutil, signal, subprocess, sys, threading
signal.signal(signal.SIGTERM, signal.SIG_IGN)
signal.signal(signal.SIGINT, signal.SIG_IGN)
fd, scratch, cmd = int(sys.argv[1]), sys.argv[2], sys.argv[3:]
server = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, restore_signals=True,
                          preexec_fn=lambda: [signal.signal(s, signal.SIG_DFL) for s in (2, 15)])
gone = threading.Event()
def watch():
    while os.read(fd, 1):
        pass
    gone.set()
    os.killpg(0, signal.SIGTERM)
    try:
        server.wait(timeout=5)
    except subprocess.TimeoutExpired:
        pass
    if scratch:
        shutil.rmtree(scratch, ignore_errors=True)
    os.killpg(0, signal.SIGKILL)
watcher = threading.Thread(target=watch, daemon=True)
watcher.start()
code = server.wait()
if gone.is_set():
    watcher.join(10)
sys.exit(code if code >= 0 else 128 - code)
"""


def _serve(rrd: Path, port: int, web_port: int, scratch: Path | None = None) -> int:
    cmd = [
        rerun_binary(),
        "--serve-web",
        "--bind",
        "127.0.0.1",
        "--port",
        str(port),
        "--web-viewer-port",
        str(web_port),
        str(rrd),
    ]
    # `rerun` on PATH is a Python wrapper around the real binary: the watchdog, the wrapper and
    # the binary run in one process group of their own, so that stopping the group stops every
    # process of the server. The server's stderr goes to a file, not a pipe nobody reads until
    # the end (a full pipe would block the server).
    errlog = tempfile.TemporaryFile()
    lifeline_r, lifeline = os.pipe()
    try:
        proc = subprocess.Popen(
            [sys.executable, "-c", WATCHDOG, str(lifeline_r), str(scratch or ""), *cmd],
            env=private_env(),
            pass_fds=(lifeline_r,),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=errlog,
            start_new_session=True,
        )
    finally:
        os.close(lifeline_r)
    released: list[bool] = []

    def release() -> None:  # netsim lets go of the group: the watchdog stops what is left of it
        if not released:
            released.append(True)
            os.close(lifeline)

    try:
        url = f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp://127.0.0.1:{port}/proxy"
        return _wait_for(proc, errlog, url, release)
    finally:
        release()


def _wait_for(proc: subprocess.Popen[bytes], errlog: Any, url: str, release: Callable[[], None]) -> int:
    """Serve until the server stops or netsim is told to stop (then stop the server's group)."""

    def stop(signum: int, frame: object) -> None:
        raise _Stop(128 + signum)

    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        # said only once Ctrl-C does it: printed before the handler was in place, a signal
        # just after it was netsim's own Interrupted, and the watchdog stopped the server
        print(f"serving the web viewer at {url} (Ctrl-C to stop)", flush=True)
        code = proc.wait()
    except _Stop as halt:
        for s in old:  # a second Ctrl-C while the server's group stops must not cut that short
            signal.signal(s, signal.SIG_IGN)
        release()
        _stop_group(proc)
        print("netsim: stopped the Rerun server", file=sys.stderr)
        return halt.code
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    if code != 0:
        errlog.seek(max(0, errlog.seek(0, os.SEEK_END) - 4096))
        err = errlog.read().decode(errors="replace").strip().splitlines()
        errlog.close()
        raise ReplayError(f"the Rerun server stopped: {err[-1] if err else f'exit code {code}'}")
    errlog.close()
    return 0
