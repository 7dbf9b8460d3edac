"""The warm server a sweep's local cluster forks its workers from (netsim/sweep/warm.py): what
the workers get from it, the paths it imports from, and what is left of it after a sweep."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

ROOT = Path(__file__).resolve().parents[2]
URBAN = ROOT / "scenarios" / "urban.toml"
EXE = str(Path(sys.executable).with_name("netsim"))

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="reads /proc; the forkserver is a POSIX start method"
)

SWEEP = """
[sweep]
name = "w"
base = "BASE"
seeds = 3
duration_s = 6.0
[set]
"users.count" = 12
"""


def sweep_file(tmp_path: Path) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(SWEEP.replace("BASE", str(URBAN)))
    return p


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def popen(cmd: list[str], **kwargs) -> subprocess.Popen:
    """``cmd`` in the background, its output piped (text), no stdin."""
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL, **kwargs
    )


def finish(proc: subprocess.Popen, timeout: float) -> tuple[str, str]:
    """Its output once it ends; the test fails with its stderr's end if it has not by ``timeout``."""
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f"it did not end in {timeout} s: {err[-3000:]}")


def watched(cmd: list[str], **popen_args) -> tuple[subprocess.CompletedProcess, set[str]]:
    """Run ``cmd`` to its end, and say how its processes were started, polled every 10 ms:
    "forked" for a child of a forkserver, "spawned" for multiprocessing's spawned children."""
    proc = popen(cmd, **popen_args)
    seen: set[str] = set()
    while proc.poll() is None:
        try:
            for kid in psutil.Process(proc.pid).children(recursive=True):
                line = " ".join(kid.cmdline())
                if "spawn_main" in line:
                    seen.add("spawned")
                elif "forkserver" in line and kid.ppid() != proc.pid:
                    seen.add("forked")
        except psutil.Error:
            pass
        time.sleep(0.01)
    out, err = proc.communicate()
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err), seen


_PROBE = """
import json, os, sys
sys.path.insert(0, sys.argv[1])  # a checkout of the caller's own, first on its path
import netsim
from contextlib import ExitStack
from netsim.sweep import runner, warm


def blas_threads():  # numpy's own OpenBLAS threads (fixed when it loads: in the server), or None
    import ctypes
    import glob

    import numpy

    for lib in glob.glob(os.path.dirname(numpy.__file__) + ".libs/libscipy_openblas*"):
        for name in ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads"):
            if hasattr(ctypes.CDLL(lib), name):
                return getattr(ctypes.CDLL(lib), name)()
    return None


def probe():  # in each worker, before it has run anything
    from netsim import kernels, rng

    parent = f"/proc/{os.getppid()}"
    status = dict(line.split(":", 1) for line in open(parent + "/status").read().splitlines())
    return [
        bool(kernels._blocked_serial.signatures),  # loaded by the server's warm-up runs
        bool(rng._philox_nb.signatures),
        int(status["Threads"]),  # the server forks with no other thread running
        "forkserver" in open(parent + "/cmdline").read(),
        blas_threads() in (1, None),  # one run per worker, one thread each
        warm.netsim_origin(),
        [k for k in ("PYTHONSAFEPATH", "NETSIM_WARM_ENV") if k in os.environ],
        os.environ.get("PYTHONPATH"),
    ]


if __name__ == "__main__":
    with ExitStack() as stack:
        cluster, client, warmed = runner.local_cluster(stack, 2, warm.acquire())
        try:
            print(json.dumps([warmed, warm.netsim_origin(), *client.run(probe).values()]))
        finally:
            client.close()
            cluster.close()
            warm.release()
"""


def test_workers_are_forked_warm_single_threaded_with_the_callers_netsim(tmp_path):
    """The workers come from a single-threaded server that loaded the kernels, with OpenBLAS on
    one thread, and run the netsim of the caller's own path (here a checkout put first on it,
    which the server's default path would not have had), with none of the server's start
    variables and the caller's PYTHONPATH."""
    checkout = tmp_path / "checkout"
    checkout.mkdir()
    (checkout / "netsim").symlink_to(ROOT / "netsim")
    script = tmp_path / "probe.py"
    script.write_text(_PROBE)
    env = {**os.environ, "PYTHONPATH": "/nonexistent-of-the-caller"}
    r = subprocess.run(
        [sys.executable, str(script), str(checkout)],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=180,
        env=env,
    )
    assert r.returncode == 0, r.stderr
    warmed, origin, *workers = json.loads(r.stdout)
    assert warmed is True and origin == str(checkout / "netsim")
    assert workers == [[True, True, 1, True, True, origin, [], "/nonexistent-of-the-caller"]] * 2


@pytest.mark.parametrize("shadow", ["a netsim folder", "a netsim.py"])
def test_a_sweep_from_a_folder_that_shadows_netsim_forks_warm_workers(tmp_path, shadow):
    """Python 3.11's forkserver puts the current folder first on its path: from the parent of a
    netsim clone, or beside a netsim.py, the server imported (and ran) the wrong netsim and
    every sweep failed. It starts with PYTHONSAFEPATH=1 and the caller's path."""
    here = tmp_path / "here"
    marker = tmp_path / "ran"
    if shadow == "a netsim folder":
        (here / "netsim" / "netsim").mkdir(parents=True)  # a clone's folder: a namespace package
        (here / "netsim" / "netsim" / "__init__.py").write_text(f"open({str(marker)!r}, 'w')\n")
    else:
        here.mkdir()
        (here / "netsim.py").write_text(f"open({str(marker)!r}, 'w')\n")
    out = tmp_path / "out"
    cmd = [EXE, "sweep", str(sweep_file(tmp_path)), "--workers", "2", "--out", str(out)]
    r, seen = watched(cmd, cwd=here)
    assert r.returncode == 0, r.stderr
    assert seen == {"forked"}, seen  # warm, not the spawned workers of the fallback
    assert not marker.exists()
    assert [x["status"] for x in rows(out / "results.csv")] == ["ok"] * 3


def test_a_server_killed_amid_its_warm_up_gives_spawned_workers_and_every_row(tmp_path):
    """The server dies before it forks the workers: the cluster is started again with spawned
    workers, every row is written, and the nanny's error about the dead server is not shown."""
    out = tmp_path / "out"
    proc = popen([EXE, "sweep", str(sweep_file(tmp_path)), "--workers", "2", "--out", str(out)])
    server = _server_of(proc)
    time.sleep(0.3)  # amid the interpreter's start or the warm-up (about 1.5 s)
    assert not server.children(), "the server forked before the test could kill it"
    server.kill()
    _, err = finish(proc, 180)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "ERROR" not in err, err
    assert [x["status"] for x in rows(out / "results.csv")] == ["ok"] * 3


def _server_of(proc: subprocess.Popen) -> psutil.Process:
    deadline = time.time() + 60
    while time.time() < deadline and proc.poll() is None:
        try:
            for kid in psutil.Process(proc.pid).children():
                if "forkserver" in " ".join(kid.cmdline()):
                    return kid
        except psutil.Error:
            pass
        time.sleep(0.005)
    raise AssertionError("the sweep started no forkserver")


def _session_alive(sid: int) -> list[int]:
    alive = []
    for p in psutil.process_iter():
        try:
            if os.getsid(p.pid) == sid and p.status() != psutil.STATUS_ZOMBIE:
                alive.append(p.pid)
        except (psutil.Error, OSError):
            pass
    return alive


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize(("cache", "after"), [("warm", 0.6), ("cold", 3.0), ("cold", 0.2)])
def test_a_signal_to_the_group_amid_the_warm_up_is_one_line_and_leaves_no_process(
    tmp_path, sig, cache, after
):
    """A terminal's Ctrl-C or a SIGTERM to the job reaches the server too: while the command
    imports Dask (the server was left behind, compiling), or amid its warm-up (1.5 s; tens of
    seconds of compiling with a cold numba cache). The command exits at once with its one line,
    nothing prints a traceback, and the server does not outlive it: it ignores SIGINT, and the
    stopped command kills it."""
    env = dict(os.environ)
    if cache == "cold":
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba")
    proc = popen(
        [EXE, "sweep", str(sweep_file(tmp_path)), "--workers", "2", "--out", str(tmp_path / "out")],
        start_new_session=True,
        env=env,
    )
    server = _server_of(proc)
    time.sleep(after)
    assert not server.children(), "the server forked before the test could signal the group"
    os.killpg(proc.pid, sig)
    t0 = time.monotonic()
    _, err = finish(proc, 120)
    took = time.monotonic() - t0
    assert proc.returncode == 128 + sig, err
    assert "interrupted" in err and "Traceback" not in err and "ERROR" not in err, err
    assert took < 10, f"the command took {took:.1f} s to stop"
    deadline = time.time() + 10
    while _session_alive(proc.pid) and time.time() < deadline:
        time.sleep(0.05)
    assert not _session_alive(proc.pid)


_AFTER = """
import json, multiprocessing, os, signal, sys
from pathlib import Path
from multiprocessing import forkserver
from netsim.sweep import load_sweep, run_sweep, warm


def state(path):  # in a process of the caller's own, forked from the process's forkserver
    from netsim import kernels  # loaded by netsim's warm-up in its server's children only

    loaded = bool(kernels._blocked_serial.signatures)
    Path(path).write_text(json.dumps([sigint(), loaded]))


def sigint():  # what this process does with a Ctrl-C
    kinds = {signal.default_int_handler: "raise", signal.SIG_IGN: "ignore"}
    return kinds.get(signal.getsignal(signal.SIGINT), "?")


def child_state(ctx, path):
    proc = ctx.Process(target=state, args=(str(path),))
    proc.start()
    proc.join(60)
    return json.loads(Path(path).read_text())


def kill_the_server(row, k, n):  # amid the sweep, its workers forked: multiprocessing starts one again
    if k == 1:
        os.kill(forkserver._forkserver._forkserver_pid, signal.SIGKILL)


def servers():
    import psutil

    return [p.pid for p in psutil.Process().children() if "forkserver" in " ".join(p.cmdline())]


if __name__ == "__main__":
    step = lambda what: print(what, file=sys.stderr, flush=True)  # where a hang was
    fs, sw, out = forkserver._forkserver, load_sweep(Path(sys.argv[1])), Path(sys.argv[2])
    report = {"before": list(fs._preload_modules), "sigint": sigint()}
    with warm.warm_server():
        run_sweep(sw, out / "1", workers=2)
        step("1")
        first = fs._forkserver_pid
        run_sweep(sw, out / "2", workers=2)
        report["kept"] = first is not None and fs._forkserver_pid == first
        # a later sweep of the block, its server killed: the one multiprocessing starts again
        # imports nothing from the current folder (a netsim.py there)
        run_sweep(sw, out / "2k", workers=2, on_row=kill_the_server)
    report["stopped"] = fs._forkserver_pid is None and not servers()
    step("2")
    run_sweep(sw, out / "3", workers=2, on_row=kill_the_server)
    report["after"] = [fs._forkserver_pid, list(fs._preload_modules), servers()]
    step("3")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["json"])  # the caller's own forkserver, running: left alone
    report["mine"] = [child_state(ctx, out / "a.json")]
    mine = fs._forkserver_pid
    run_sweep(sw, out / "4", workers=2)
    step("4")
    again = child_state(ctx, out / "b.json")
    report["mine"] += [fs._forkserver_pid == mine, list(fs._preload_modules), again]
    print(json.dumps(report))
"""


def test_a_sweep_leaves_no_server_and_keeps_one_only_when_asked(tmp_path):
    """A sweep stops its server at its end (and the one multiprocessing started again after it
    was killed) and gives multiprocessing back its preload list as it was; within
    warm_server() one server serves every sweep; a forkserver the caller runs is left as it is
    (the sweep spawns its workers), and its children are not netsim's. From a folder with a
    netsim.py, which a restarted server must not import."""
    script = tmp_path / "after.py"
    script.write_text(_AFTER)
    here = tmp_path / "here"
    here.mkdir()
    (here / "netsim.py").write_text("raise SystemExit('the wrong netsim')\n")
    proc = popen([sys.executable, str(script), str(sweep_file(tmp_path)), str(tmp_path / "out")], cwd=here)
    out, err = finish(proc, 240)  # a hang shows the steps the script got through
    assert proc.returncode == 0, err
    got = json.loads(out.splitlines()[-1])
    assert got["kept"] and got["stopped"]
    # the server multiprocessing started again after the kill amid sweep 3 is stopped too
    assert got["after"] == [None, got["before"], []]
    # a plain forkserver child: Ctrl-C as in the script (raises; ignored where pytest's worker
    # ignores it), no netsim warm-up
    plain = [got["sigint"], False]
    assert got["mine"] == [plain, True, ["json"], plain]
    for k in ("1", "2", "2k", "3", "4"):
        assert [x["status"] for x in rows(tmp_path / "out" / k / "results.csv")] == ["ok"] * 3
    assert "Traceback" not in err and "the wrong netsim" not in err, err


def test_a_server_killed_after_it_forked_beside_a_netsim_py_is_started_again_cold_and_right(tmp_path):
    """The server killed once the workers run: Dask restarts them, forked from a server that
    multiprocessing starts again with its default path, the current folder first. It preloads
    nothing (netsim's preload then found the current folder's netsim.py, and the restarted
    workers died in a loop), and the workers import the command's netsim."""
    here = tmp_path / "here"
    here.mkdir()
    (here / "netsim.py").write_text("raise SystemExit('the wrong netsim')\n")
    out = tmp_path / "out"
    path = sweep_file(tmp_path)
    path.write_text(path.read_text().replace("seeds = 3", "seeds = 6"))
    proc = popen([EXE, "sweep", str(path), "--workers", "2", "--out", str(out)], cwd=here)
    server = _server_of(proc)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not (out / "results.csv").exists():
        time.sleep(0.01)
    server.kill()
    _, err = finish(proc, 180)
    assert proc.returncode == 0, err[-3000:]
    assert "Traceback" not in err and "the wrong netsim" not in err, err[-3000:]
    got = rows(out / "results.csv")
    assert sorted(x["status"] for x in got) == ["ok"] * 6 and len({x["run_id"] for x in got}) == 6


def test_a_warm_cluster_that_fails_to_start_releases_the_server_once(tmp_path, monkeypatch):
    """The warm cluster fails to start (here: its first start raises), and then the spawned
    one too: the server is released once, not twice (the count of clusters on it went below
    zero, and a later sweep's server would have outlived it), and nothing of it is left."""
    from multiprocessing import forkserver

    from netsim.sweep import load_sweep, run_sweep, runner, warm

    if forkserver._forkserver._forkserver_pid is not None:
        pytest.skip("this process already runs a forkserver: the sweep would spawn its workers")
    starts: list[int] = []

    def failing(workers: int):
        starts.append(workers)
        raise RuntimeError("no cluster")

    monkeypatch.setattr(runner, "start_cluster", failing)
    with pytest.raises(RuntimeError, match="no cluster"):
        run_sweep(load_sweep(sweep_file(tmp_path)), tmp_path / "out", workers=2)
    assert starts == [2, 2]  # the warm cluster, then the spawned one
    assert warm._ours == {"pid": None, "previous": None, "held": 0, "users": 0}
    assert forkserver._forkserver._forkserver_pid is None


_THREADS = """
import sys, threading
from pathlib import Path
from netsim.sweep import load_sweep, run_sweep

if __name__ == "__main__":
    sweeps, out = [load_sweep(Path(p)) for p in sys.argv[1:3]], Path(sys.argv[3])
    one = lambda k: run_sweep(sweeps[k - 1], out / str(k), workers=2)
    runs = [threading.Thread(target=one, args=(k,)) for k in (1, 2)]
    for t in runs:
        t.start()
    for t in runs:
        t.join()
"""


def test_two_sweeps_in_two_threads_of_one_process_both_finish_whole(tmp_path):
    """Two local-cluster sweeps started at once in two threads of one process: about one time in
    five the longer hung with its workers idle, or ended with no row and no error (spawned
    workers too), and one thread's end stopped the server under the other's workers. They run
    one after the other now. Three tries, each with every row of both."""
    script = tmp_path / "threads.py"
    script.write_text(_THREADS)
    short = sweep_file(tmp_path)
    long = tmp_path / "long.toml"  # still running seconds after the short one has ended
    long.write_text(short.read_text().replace("seeds = 3", "seeds = 4").replace("= 6.0", "= 900.0"))
    for k in range(3):
        out = tmp_path / f"out{k}"
        proc = popen([sys.executable, str(script), str(short), str(long), str(out)])
        _, err = finish(proc, 120)
        assert proc.returncode == 0, err
        assert "Traceback" not in err and "WARNING" not in err, err
        assert [x["status"] for x in rows(out / "1" / "results.csv")] == ["ok"] * 3
        assert [x["status"] for x in rows(out / "2" / "results.csv")] == ["ok"] * 4
