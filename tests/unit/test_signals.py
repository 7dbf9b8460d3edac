"""Signals are held inside critical sections and raised (or reported) once they end."""

from __future__ import annotations

import os
import signal

import pytest

from netsim.signals import Interrupted, acknowledge, critical, interruptible, shielded


def test_a_signal_inside_a_critical_section_waits_for_its_end():
    done = []
    with pytest.raises(Interrupted) as stop, interruptible():
        with critical():
            os.kill(os.getpid(), signal.SIGTERM)
            done.append("after the signal")  # still running: the section is not cut
        done.append("never")  # raised at the end of the section
    assert done == ["after the signal"] and stop.value.code == 143


def test_nested_sections_hold_until_the_outermost_ends():
    with pytest.raises(Interrupted) as stop, interruptible():
        with critical():
            with critical():
                os.kill(os.getpid(), signal.SIGINT)
            assert True  # the inner end does not raise
        pytest.fail("the outer end raises")
    assert stop.value.code == 130


def test_shielded_reports_instead_of_raising():
    with interruptible():
        with shielded() as held:
            with critical():  # a close inside: its end does not raise either
                os.kill(os.getpid(), signal.SIGINT)
                os.kill(os.getpid(), signal.SIGINT)
        assert held.code == 130


def test_outside_a_section_the_signal_raises_at_once():
    with pytest.raises(Interrupted), interruptible():
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(10**6):  # the handler runs between bytecodes, well before this ends
            pass
        pytest.fail("not interrupted")


def test_after_the_first_signal_the_clean_up_is_not_cut():
    with interruptible():
        with pytest.raises(Interrupted):
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(10**6):
                pass
        acknowledge()  # caught: the command finishes up (else the scope's end raises it again)
        os.kill(os.getpid(), signal.SIGINT)  # a second Ctrl-C while the command finishes up
        for _ in range(10**5):
            pass  # not interrupted: held


def test_a_signal_inside_a_finaliser_is_raised_after_it():
    """A signal that lands in a ``__del__`` (llvmlite's run while numba compiles) is dropped by
    Python with an "Exception ignored" traceback; netsim delivers it again, so the command stops
    with 143 and prints no traceback. (Found by a SIGTERM at a random moment of a fresh run.)"""
    import subprocess
    import sys

    code = (
        "import os, signal, time\n"
        "from netsim import signals\n"
        "signals.install()\n"
        "class Slow:\n"
        "    def __del__(self):\n"
        "        os.kill(os.getpid(), signal.SIGTERM)\n"
        "        time.sleep(0.2)\n"
        "try:\n"
        "    x = Slow()\n"
        "    del x\n"
        "    for _ in range(100):\n"
        "        time.sleep(0.01)\n"
        "    print('not interrupted')\n"
        "except signals.Interrupted as stop:\n"
        "    print('interrupted', stop.code)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.stdout.split() == ["interrupted", "143"], (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr, r.stderr


def test_a_signal_while_a_record_is_encoded_stays_a_signal(monkeypatch):
    # orjson calls back into Python for a strided array; an Interrupted raised there (a SIGTERM
    # landing in that call: seen once in CI as exit 1 instead of 143) must come out as itself,
    # not as the TypeError orjson wraps it in
    import numpy as np

    from netsim.record import mcap_sink
    from netsim.record.records import AssociationRecord

    def interrupted(obj):
        raise Interrupted(143)

    monkeypatch.setattr(mcap_sink, "_default", interrupted)
    strided = np.arange(6, dtype=np.int64)[::2]  # not contiguous: orjson hands it to _default
    record = AssociationRecord(0, strided, strided.copy(), 0)
    with pytest.raises(Interrupted) as info:
        mcap_sink.encode(record)
    assert info.value.code == 143


def test_a_second_signal_inside_the_finaliser_hook_is_not_lost():
    """A signal that lands while netsim's hook handles the first (a hammered Ctrl-C) must not be
    raised inside the hook, where Python drops it too and the command runs on with every later
    signal held: it exited 0 under CI. The hook's own re-delivery stops the command."""
    import subprocess
    import sys

    code = (
        "import os, signal, threading, time\n"
        "from netsim import signals\n"
        "signals.install()\n"
        "real = threading.Timer\n"
        "def timer(*a, **k):\n"  # the hook schedules its re-delivery: a second signal lands now
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "    time.sleep(0.05)\n"
        "    return real(*a, **k)\n"
        "signals.threading.Timer = timer\n"
        "class Slow:\n"
        "    def __del__(self):\n"
        "        os.kill(os.getpid(), signal.SIGTERM)\n"
        "        time.sleep(0.05)\n"
        "try:\n"
        "    x = Slow()\n"
        "    del x\n"
        "    for _ in range(100):\n"
        "        time.sleep(0.01)\n"
        "    print('not interrupted')\n"
        "except signals.Interrupted as stop:\n"
        "    print('interrupted', stop.code)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.stdout.split() == ["interrupted", "143"], (r.stdout, r.stderr)
    assert "Exception ignored" not in r.stderr, r.stderr


def test_a_signal_inside_a_compiled_kernel_is_still_a_signal():
    """A signal handled while a numba function runs comes back as SystemError ("returned a
    result with an exception set") caused by Interrupted, and SimPy re-raises a copy caused by
    that: seen under CI as exit 1 with a traceback instead of 130."""
    from netsim.signals import interruption

    stop = Interrupted(130)
    inner = SystemError("CPUDispatcher(<function _shortlists>) returned a result with an exception set")
    inner.__cause__ = stop
    outer = SystemError(*inner.args)
    outer.__cause__ = inner
    assert interruption(outer) is stop
    assert interruption(SystemError("a real bug")) is None
    loop = ValueError("x")
    loop.__context__ = loop  # a cycle does not hang
    assert interruption(loop) is None


_SWALLOWED = """
import os, signal, sys, threading, time
from netsim import signals

signals.REDELIVER_S = 0.3
mode = sys.argv[1]

def spin(seconds):
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        time.sleep(0.01)

def swallowed():
    try:
        spin(4)
    except signals.Interrupted:
        if mode == "acknowledge":
            signals.acknowledge()
        # else: swallowed, as C code that clears the error would

threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT)).start()
if mode == "scope":  # swallowed in the scope: raised at its end, and nothing comes after it
    try:
        with signals.interruptible():
            swallowed()
    except signals.Interrupted as stop:
        print("at the scope's end", stop.code)
else:
    signals.install()
    swallowed()
    if mode == "twice":  # the signal came again, and was swallowed again: no third time
        swallowed()
    if mode == "handler":  # the handler is no longer netsim's: not ours to raise again
        signal.signal(signal.SIGINT, signal.default_int_handler)
try:
    spin(1.5)
    print("ran on")
except (signals.Interrupted, KeyboardInterrupt) as stop:
    print("delivered again", getattr(stop, "code", "KeyboardInterrupt"))
"""


@pytest.mark.parametrize(
    ("mode", "want"),
    [
        ("swallow", "delivered again 130"),
        ("acknowledge", "ran on"),
        ("twice", "ran on"),
        ("scope", "at the scope's end 130\nran on"),
        ("handler", "ran on"),
    ],
)
def test_a_swallowed_interruption_is_delivered_again(mode, want):
    """An Interrupted that C code swallowed would leave the command running with every later
    signal held (a Ctrl-C that does nothing): unacknowledged, the signal comes again, once; a
    command that caught it (and acknowledged) finishes up in peace; a scope that swallowed it
    raises it at its end, and what comes after the scope runs on."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _SWALLOWED, mode], capture_output=True, text=True, timeout=30)
    assert out.stdout.strip() == want, out.stderr


_FINISHED = """
import os, signal, sys, time
import netsim.cli
from netsim import signals

def command(**kwargs):  # swallows its signal and finishes long before it would come again
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.5)
    except signals.Interrupted:
        pass
    if sys.argv[1] == "settle":  # a sweep's clean-up, after it
        signals.settle()
    if sys.argv[1] == "exit":  # sweep, replay and compare end with sys.exit(their code)
        sys.exit(0)
    if sys.argv[1] == "scope":  # swallowed before a scope: raised where it begins
        with signals.interruptible():
            print("never")
    return 0

netsim.cli.cli.main = command
netsim.cli.main([])
"""


@pytest.mark.parametrize("after", ["nothing", "settle", "exit", "scope"])
def test_a_command_that_swallowed_its_signal_and_finished_still_exits_143(after):
    """Before the watchdog's REDELIVER_S a command could finish with exit 0 after a SIGTERM
    swallowed in C code; a sweep's clean-up (``settle``) hid it too: the signal sets the exit."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _FINISHED, after], capture_output=True, text=True, timeout=60)
    assert (out.returncode, out.stderr.strip(), out.stdout) == (143, "netsim: interrupted", ""), out.stderr


def test_settle_keeps_the_interruption_on_record_and_acknowledge_clears_it():
    code = """
import os, signal, time
from netsim import signals
signals.REDELIVER_S = 0.3
signals.install()
try:
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(0.1)
except signals.Interrupted:
    pass
signals.settle()
time.sleep(1.0)  # the watchdog, off: no signal comes again
print(signals.unacknowledged().code)
signals.acknowledge()
print(signals.unacknowledged())
"""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["130", "None"], out.stderr


_SWEEP = """
import os, signal, sys, time
import netsim.cli
import netsim.sweep.runner as runner
from netsim import signals

signals.REDELIVER_S = 1e6  # never delivered again: the exit code must come from the record

real = runner.run_task

def swallowing(task, log_dir=None):  # the first run swallows a SIGTERM, as C code could
    if task.seed == 1:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.5)
        except signals.Interrupted:
            pass
    return real(task, log_dir)

runner.run_task = swallowing
netsim.cli.main(["sweep", sys.argv[1], "--serial", "--out", sys.argv[2]])
"""


def test_a_sweep_that_swallowed_its_signal_still_exits_143(tmp_path):
    """The sweep's clean-up used to acknowledge every interruption, seen or not: a SIGTERM
    swallowed in a run then ended the sweep with exit 0."""
    import subprocess
    import sys
    from pathlib import Path

    base = Path(__file__).resolve().parents[2] / "scenarios" / "paper" / "base.toml"
    sweep = tmp_path / "s.toml"
    head = f'[sweep]\nname = "s"\nbase = "{base}"\nseeds = 2\nduration_s = 3.0\n'
    sweep.write_text(head + '[set]\n"scenario.warmup_s" = 0.0\n')
    out = subprocess.run(
        [sys.executable, "-c", _SWEEP, str(sweep), str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 143, out.stderr
    assert "netsim: interrupted; finished runs are in" in out.stderr
    rows = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert len(rows) == 3 and all(",ok," in r for r in rows[1:]), rows  # both runs finished


_REPLAY = """
import os, signal, sys, time
import netsim.cli
import replay.app as app
from netsim import signals

signals.REDELIVER_S = 1e6
real = app.save_rrd

def swallowing(run, path):  # the write swallows a SIGINT, as C code could
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.5)
    except signals.Interrupted:
        pass
    real(run, path)

app.save_rrd = swallowing
netsim.cli.main(["replay", sys.argv[1], "--save", sys.argv[2]])
"""


def test_a_replay_that_swallowed_its_signal_says_its_recording_is_whole(tmp_path):
    """Raised once the recording was committed, the interruption must not send the user to a
    partial file that no longer exists: exit 130, the recording whole where it was asked for."""
    import subprocess
    import sys
    from pathlib import Path

    from tests.cli_helpers import netsim_here

    root = Path(__file__).resolve().parents[2]
    log, rrd = tmp_path / "run.mcap", tmp_path / "run.rrd"
    urban = str(root / "scenarios" / "urban.toml")
    made = netsim_here("run", urban, "--duration", "3", "--out", str(log), "-q")
    assert made.returncode == 0, made.stderr
    out = subprocess.run(
        [sys.executable, "-c", _REPLAY, str(log), str(rrd)], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 130, out.stderr
    assert out.stderr.strip().endswith(f"netsim: interrupted; the recording is whole: {rrd}"), out.stderr
    assert rrd.stat().st_size > 0 and not list(tmp_path.glob("*.partial"))


_RUN = """
import os, signal, sys, time
import netsim.cli
import netsim.cli_run as cli_run
from netsim import signals

signals.REDELIVER_S = 1e6
real = cli_run._simulate

def swallowing(*args):  # the run swallows a SIGTERM, as C code could, then runs to its end
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.5)
    except signals.Interrupted:
        pass
    return real(*args)

cli_run._simulate = swallowing
netsim.cli.main(["run", sys.argv[1], "--duration", "3", "--out", sys.argv[2]])
"""


def test_a_run_that_swallowed_its_signal_says_where_its_whole_log_is(tmp_path):
    """Raised at the end of the run's scope, the interruption still names the log, which the run
    closed whole: exit 143, no results table."""
    import subprocess
    import sys
    from pathlib import Path

    from netsim.log.reader import open_log

    urban = Path(__file__).resolve().parents[2] / "scenarios" / "urban.toml"
    log = tmp_path / "run.mcap"
    out = subprocess.run(
        [sys.executable, "-c", _RUN, str(urban), str(log)], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 143, out.stderr
    assert out.stderr.strip().endswith(f"netsim: interrupted; log finished up to the interruption: {log}")
    assert out.stdout == ""
    assert len(open_log(log).messages["/ue/state"]) == 6  # 3 s of 0.5 s ticks: all of them


_OPENED = """
import os, signal, sys, time
import netsim.cli
from netsim.record.mcap_sink import McapSink
import replay.app as app

real_open, real_file = McapSink.open, app.AtomicFile

def signalled():  # a SIGTERM the moment the partial file exists, before anyone holds it
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(0.2)

def opened(path, loaded, force=False):
    sink = real_open(path, loaded, force)
    signalled()
    return sink

def made(*args, **kwargs):
    out = real_file(*args, **kwargs)
    signalled()
    return out

McapSink.open = opened
app.AtomicFile = made
netsim.cli.main(sys.argv[1:])
"""


def test_a_signal_just_after_the_partial_file_appears_leaves_no_stray_partial(tmp_path):
    """The log's partial file was created before the run's signal scope: a SIGTERM in between
    exited 143 and left ``r.mcap.partial`` behind, unnamed (seen once in CI). Now the log is
    closed whole; a recording is named as the recording so far."""
    import subprocess
    import sys
    from pathlib import Path

    from netsim.log.reader import open_log

    urban = Path(__file__).resolve().parents[2] / "scenarios" / "urban.toml"
    log, rrd = tmp_path / "r.mcap", tmp_path / "r.rrd"

    def netsim(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-c", _OPENED, *args], capture_output=True, text=True, timeout=300
        )

    out = netsim("run", str(urban), "--duration", "3", "--out", str(log), "-q")
    assert out.returncode == 143, out.stderr
    assert out.stderr.strip() == f"netsim: interrupted; log finished up to the interruption: {log}"
    assert not list(tmp_path.glob("*.partial")) and not open_log(log).truncated
    out = netsim("replay", str(log), "--save", str(rrd))
    assert out.returncode == 143, out.stderr
    said = out.stderr.strip()
    assert said.startswith("netsim: interrupted; the recording so far is in "), said
    assert Path(said.rsplit(" ", 1)[1]).exists() and not rrd.exists()


_WRAPPED = """
import os, signal, time
import netsim.cli
import netsim.cli_run

class Field:  # a signal inside __set_name__ comes back as a RuntimeError caused by it
    def __set_name__(self, owner, name):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.2)

def importing(*args, **kwargs):  # a lazy import that defines a class, cut by the signal
    class Plan:
        candidates = Field()

netsim.cli_run.run_command = importing
netsim.cli.main(["run", "any.toml"])
"""


def test_a_signal_that_python_wraps_in_another_error_is_still_a_signal():
    """A SIGTERM during a command's lazy imports landed in a dataclass's ``__set_name__``:
    Python raised RuntimeError from the Interrupted, and the command printed a traceback and
    exited 1 (seen in CI). It is an interruption: one line, exit 143."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _WRAPPED], capture_output=True, text=True, timeout=60)
    assert (out.returncode, out.stderr.strip()) == (143, "netsim: interrupted"), out.stderr


_AT = """
import importlib, json, os, signal, sys, time

spec = json.loads(sys.argv[1])  # {"target": "module:attr.path", "when": ..., "match": ...}
module, path = spec["target"].split(":")
owner = importlib.import_module(module)
*parents, name = path.split(".")
for p in parents:
    owner = getattr(owner, p)
real = getattr(owner, name)
left = [spec.get("nth", 1)]

def signalled():
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(0.2)

def patched(*args, **kwargs):  # the first matching call: SIGTERM before or after it, or wrapped
    hit = left[0] > 0 and spec.get("match", "") in " ".join(map(str, args))
    if hit:
        left[0] -= 1
        hit = left[0] == 0  # the nth matching call
    if hit:
        if spec["when"] == "before":
            signalled()
        if spec["when"] == "wrapped":  # as Python or a library may wrap it in an error of its own
            try:
                signalled()
            except BaseException as exc:
                raise RuntimeError("wrapped") from exc
    out = real(*args, **kwargs)
    if hit and spec["when"] == "after":
        signalled()
    return out

setattr(owner, name, patched)
import netsim.cli
netsim.cli.main(sys.argv[2:])
"""


def _signal_at(target: str, when: str, *argv: str, match: str = "", env=None, nth: int = 1, popen=False):
    """``netsim ARGV`` in a subprocess with a SIGTERM at the ``nth`` call of ``target`` whose
    arguments mention ``match``: before it, after it, or wrapped in a RuntimeError."""
    import json
    import subprocess
    import sys

    spec = json.dumps({"target": target, "when": when, "match": match, "nth": nth})
    cmd = [sys.executable, "-c", _AT, spec, *argv]
    if popen:
        return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)


def _tiny_sweep(tmp_path, seeds=2, duration=3.0, grid=""):
    from pathlib import Path

    base = Path(__file__).resolve().parents[2] / "scenarios" / "paper" / "base.toml"
    sweep = tmp_path / "s.toml"
    head = f'[sweep]\nname = "s"\nbase = "{base}"\nseeds = {seeds}\nduration_s = {duration}\n'
    sweep.write_text(head + '[set]\n"scenario.warmup_s" = 0.0\n' + grid)
    return sweep


def _leftovers(folder):
    return sorted(
        str(p.relative_to(folder))
        for p in folder.rglob("*")
        if p.name.endswith((".partial", ".tmp")) or ".old-" in p.name or ".partial-" in p.name
    )


def test_a_signal_in_an_error_handler_is_one_line():
    """A first SIGTERM while the command printed a usage error came out of main()'s handler as
    a traceback, exit 1 (a reviewer's case): it is an interruption."""
    out = _signal_at("click:echo", "before", "run")
    assert (out.returncode, out.stderr.strip()) == (143, "netsim: interrupted"), out.stderr


def test_a_signal_any_code_wraps_in_another_error_is_one_line():
    """The same as a class body's RuntimeError (Python 3.11 only), from any code that wraps it."""
    out = _signal_at("netsim.cli_run:run_command", "wrapped", "run", "any.toml")
    assert (out.returncode, out.stderr.strip()) == (143, "netsim: interrupted"), out.stderr


def test_a_signal_during_the_cli_imports_is_one_line():
    """netsim.cli installs its handlers before its imports, which run before any code that
    could catch the Interrupted: a SIGTERM while click was imported was a traceback, exit 1
    (2 in 40 `netsim --version` killed 30–120 ms in). Signals are held until main()."""
    import subprocess
    import sys

    code = (
        "import os, signal, sys, time\n"
        "class Finder:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'click':\n"
        "            sys.meta_path.remove(self)\n"
        "            os.kill(os.getpid(), signal.SIGTERM)\n"
        "            time.sleep(0.2)\n"
        "        return None\n"
        "sys.meta_path.insert(0, Finder())\n"
        "from netsim.cli import main\n"
        "main(['--version'])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert (out.returncode, out.stderr.strip(), out.stdout) == (143, "netsim: interrupted", ""), out.stderr


def test_a_signal_as_a_sweep_writes_its_files_leaves_them_whole(tmp_path):
    """The results file's header, the sweep's definition and the plot of `compare` are
    written whole or not at all: a SIGTERM in the middle once left an empty results.csv
    (every resume then refused it as damaged), a stray sweep.json.tmp, a plot's temp file."""
    from netsim.sweep.runner import read_rows

    sweep = _tiny_sweep(tmp_path, grid='[grid]\n"planner.kind" = ["paper", "hover"]\n')
    out = tmp_path / "a"
    r = _signal_at("csv:writer", "before", "sweep", str(sweep), "--serial", "--out", str(out))
    assert r.returncode == 143 and _leftovers(tmp_path) == [], (r.stderr, _leftovers(tmp_path))
    r = _signal_at("pathlib:Path.replace", "before", "sweep", str(sweep), "--serial", "--out", str(out),
                   match="sweep.json.tmp")  # fmt: skip
    assert r.returncode == 143 and _leftovers(tmp_path) == [], (r.stderr, _leftovers(tmp_path))
    from tests.cli_helpers import netsim_here

    done = netsim_here("sweep", str(sweep), "--serial", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert len(read_rows(out / "results.csv")) == 4
    plot = tmp_path / "p.png"
    r = _signal_at("tempfile:mkstemp", "after", "compare", str(out), "--plot", str(plot))
    assert r.returncode == 143 and not plot.exists() and _leftovers(tmp_path) == [], r.stderr


def test_an_interrupted_serial_sweep_records_no_failure_and_leaves_no_partial_log(tmp_path):
    """A signal wrapped in another error (a compiled kernel's SystemError, a class body's
    RuntimeError) was caught by the run's ``except Exception``: the run was recorded as
    failed and the sweep went on. And with --keep-logs the in-flight run's partial log stayed
    behind, unnamed. Now the sweep stops at once, the run has no row (it runs again on
    resume) and its partial log is removed."""
    from netsim.sweep.runner import read_rows

    sweep = _tiny_sweep(tmp_path, seeds=3)
    out = tmp_path / "w"
    argv = ("sweep", str(sweep), "--serial", "--keep-logs", "--out", str(out))
    r = _signal_at("netsim.engine:Simulation.run", "wrapped", *argv)
    assert r.returncode == 143, r.stderr
    assert "FAILED" not in r.stderr and "[2/3]" not in r.stderr, r.stderr
    assert read_rows(out / "results.csv") == {} and _leftovers(tmp_path) == [], _leftovers(tmp_path)
    r = _signal_at("netsim.engine:Simulation.run", "before", *argv)
    assert r.returncode == 143 and _leftovers(tmp_path) == [], (r.stderr, _leftovers(tmp_path))
    # a worker killed mid-run leaves its partial log and no row: the run again removes it
    from tests.cli_helpers import netsim_here

    assert netsim_here(*argv).returncode == 0
    csv_path = out / "results.csv"
    header, first, *rest = csv_path.read_text().splitlines(keepends=True)
    log = next((out / "logs").glob(f"{first.split(',')[0]}*.mcap"))
    log.rename(log.with_name(log.name + ".partial"))
    csv_path.write_text(header + "".join(rest))
    assert netsim_here(*argv).returncode == 0
    assert log.exists() and _leftovers(tmp_path) == [] and len(read_rows(csv_path)) == 3


def test_a_signal_as_an_export_or_a_replay_commits_leaves_no_stray_file(tmp_path):
    """export-scene --force over an earlier scene left its hidden ``.NAME.old-PID`` folder
    when the signal came as it was removed; export-trace's partial trace must go; a replay
    whose signal came as its recording was moved into place named the partial file, gone."""
    from pathlib import Path

    from tests.cli_helpers import netsim_here

    urban = str(Path(__file__).resolve().parents[2] / "scenarios" / "urban.toml")
    scene = tmp_path / "scene"
    assert netsim_here("export-scene", urban, "--sionna", str(scene)).returncode == 0
    r = _signal_at("shutil:rmtree", "before", "export-scene", urban, "--sionna", str(scene), "--force",
                   match=".old-")  # fmt: skip
    assert r.returncode == 143 and _leftovers(tmp_path) == [], (r.stderr, _leftovers(tmp_path))
    assert (scene / "scene.xml").exists()
    log = tmp_path / "run.mcap"
    assert netsim_here("run", urban, "--duration", "3", "--out", str(log), "-q").returncode == 0
    trace, whole = tmp_path / "t.csv", tmp_path / "whole.csv"
    r = _signal_at("os:fdopen", "after", "export-trace", str(log), "--format", "csv", "--out", str(trace))
    assert r.returncode == 143 and _leftovers(tmp_path) == [], r.stderr  # whole, or not there
    assert netsim_here("export-trace", str(log), "--format", "csv", "--out", str(whole)).returncode == 0
    assert not trace.exists() or trace.read_bytes() == whole.read_bytes()
    whole.unlink()
    rrd = tmp_path / "run.rrd"
    r = _signal_at("os:unlink", "after", "replay", str(log), "--save", str(rrd), match=".rrd.partial")
    assert r.returncode == 143 and r.stderr.strip() == f"netsim: interrupted; the recording is whole: {rrd}"
    assert rrd.stat().st_size > 0 and _leftovers(tmp_path) == []
    # the folder a served replay writes its recording into goes too, if nothing was in it yet
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    env = {**os.environ, "TMPDIR": str(scratch)}
    r = _signal_at("tempfile:mkdtemp", "after", "replay", str(log), "--serve", env=env)
    assert (r.returncode, r.stderr.strip()) == (143, "netsim: interrupted") and not list(scratch.iterdir())


def _child_signals(queue):  # a multiprocessing child that imports the CLI module
    import signal

    import netsim.cli  # noqa: F401
    from netsim import signals

    # as the process started (SIG_DFL, or SIG_IGN where the parent ignores it: a CI harness)
    queue.put((signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, signal.SIG_IGN), signals._holding))


def test_a_process_multiprocessing_starts_keeps_the_default_sigterm():
    """Dask's workers, spawned from the console script, import netsim.cli as their
    ``__mp_main__``: its hold (released only by main(), never called there) made every worker
    hold its SIGTERM, so an interrupted sweep waited for Dask to kill them (a reviewer's case)."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    child = ctx.Process(target=_child_signals, args=(queue,))
    child.start()
    got = queue.get(timeout=120)
    child.join(timeout=60)
    assert got == (True, False)


def test_a_signal_while_main_installs_its_handlers_is_not_lost():
    """main() installs the handlers again over the hold since the import: a SIGTERM held in
    between was overwritten, and the run went on to its end, exit 0 (a reviewer's case)."""
    from pathlib import Path

    urban = str(Path(__file__).resolve().parents[2] / "scenarios" / "urban.toml")
    out = _signal_at(
        "netsim.signals:_reset", "after", "run", urban, "--duration", "3", "--no-log", "-q", nth=2
    )
    assert (out.returncode, out.stderr.strip()) == (143, "netsim: interrupted"), out.stderr


def test_a_bonnmotion_trace_is_a_whole_pair_or_the_sweep_message_true(tmp_path):
    """BonnMotion's trace is a pair (NAME.movements, NAME.params): a signal after the first
    left it alone. And an interrupted sweep named results files that did not exist."""
    from pathlib import Path

    from tests.cli_helpers import netsim_here

    urban = str(Path(__file__).resolve().parents[2] / "scenarios" / "urban.toml")
    log = tmp_path / "run.mcap"
    assert netsim_here("run", urban, "--duration", "3", "--out", str(log), "-q").returncode == 0
    out = _signal_at(
        "netsim.cli_export:write_atomic", "after", "export-trace", str(log), "--format", "bonnmotion"
    )
    assert out.returncode == 143, out.stderr
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != "run.mcap") == [
        "run.movements",
        "run.params",
    ]
    sweep = _tiny_sweep(tmp_path)
    out = _signal_at("netsim.sweep.runner:Results.open", "before", "sweep", str(sweep), "--serial",
                     "--out", str(tmp_path / "s"))  # fmt: skip
    assert out.returncode == 143
    said = out.stderr.strip().splitlines()[-1]
    assert said == "netsim: interrupted; no run finished; run the same command again to resume", out.stderr


def test_a_served_replay_stopped_at_any_point_leaves_no_folder_and_no_traceback(tmp_path):
    """A signal just after the recording was written, before serving began, left the served
    recording's temporary folder; a second signal while the server's group was being stopped
    was a traceback, exit 1 (a reviewer's cases)."""
    import socket
    import time
    from pathlib import Path

    from tests.cli_helpers import netsim_here

    urban = str(Path(__file__).resolve().parents[2] / "scenarios" / "urban.toml")
    log = tmp_path / "run.mcap"
    assert netsim_here("run", urban, "--duration", "3", "--out", str(log), "-q").returncode == 0
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    env = {**os.environ, "TMPDIR": str(scratch)}
    out = _signal_at("time:perf_counter", "after", "replay", str(log), "--serve", env=env, nth=2)
    assert (out.returncode, out.stderr.strip()) == (143, "netsim: interrupted") and not list(
        scratch.iterdir()
    )
    ports = []
    for _ in range(2):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            ports.append(str(s.getsockname()[1]))
    proc = _signal_at("replay.app:_stop_group", "before", "replay", str(log), "--serve", "--port", ports[0],
                      "--web-port", ports[1], env=env, popen=True)  # fmt: skip
    try:
        assert proc.stdout is not None
        deadline = time.time() + 120
        while time.time() < deadline and "serving the web viewer" not in proc.stdout.readline():
            pass
        proc.send_signal(signal.SIGTERM)  # then a second one, as the server's group stops
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143 and "Traceback" not in err, err
    assert "netsim: stopped the Rerun server" in err and not list(scratch.iterdir())


def test_an_interrupted_dask_sweep_removes_its_unfinished_runs_partial_logs(tmp_path):
    """Closing the cluster of an interrupted sweep kills the workers still amid a run: Dask
    warned of each ("Worker process still alive after 4.0 seconds, killing"), and with
    --keep-logs their partial logs stayed, unnamed (a reviewer's case). Now they are removed
    and counted in the message, and the warning, the interruption's doing, is not shown."""
    import time

    from tests.cli_helpers import start_netsim

    # runs of about 15 s in a fast hour (a worker forked warm starts its run at once): still in
    # flight when the close gives up waiting for them (about 4 s), as the test means
    sweep = _tiny_sweep(tmp_path, duration=3000.0)
    out = tmp_path / "d"
    proc = start_netsim("sweep", str(sweep), "--keep-logs", "--workers", "2", "--out", str(out))
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("logs/*.partial"))) < 2:
        time.sleep(0.1)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "still alive" not in err and "Traceback" not in err, err
    assert "the partial logs of 2 unfinished runs were removed" in err, err
    assert _leftovers(tmp_path) == []
