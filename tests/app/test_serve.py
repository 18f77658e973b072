"""`cinegen serve` as a subprocess: bad file, busy port, SIGINT.

Truths: the CLI contract (docs/app.md) (a RAFF error printed as file:line:column, exit status 2; a
busy port is an error naming the port; Ctrl-C exits 0) and the OS (a listening socket makes the
port busy)."""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cinegen_app.commands.serve import is_loopback, reserve_port, url_of

REPO = Path(__file__).resolve().parents[2]


def run_serve(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "cinegen_app.cli", "serve", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)


def test_bad_raff_file_prints_the_error_and_exits_2(tmp_path):
    """Truth: the CLI contract: RaffError text source:line:column on stderr, status 2."""
    bad = tmp_path / "bad.raff"
    bad.write_text("RAFF Bad\nrobot r {\n  link 1 { pred 0 parameters { theta } }\n}\n")
    r = run_serve(str(bad), "--port", "0")
    assert r.returncode == 2, r.stderr
    assert re.search(r"bad\.raff:\d+:\d+: ", r.stderr), r.stderr


def test_missing_file_exits_2(tmp_path):
    r = run_serve(str(tmp_path / "nope.raff"), "--port", "0")
    assert r.returncode == 2
    assert "nope.raff" in r.stderr


def test_busy_port_is_an_error_that_names_it():
    """Truth: the OS: while a socket listens on the port, serve must refuse it (viser would move on)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    port = s.getsockname()[1]
    try:
        r = run_serve("robots/fourbar.raff", "--host", "127.0.0.1", "--port", str(port))
    finally:
        s.close()
    assert r.returncode != 0
    assert f"port {port} is busy" in r.stderr


def start_fourbar(*more: str):
    """`cinegen serve robots/fourbar.raff [MORE...] --port 0` as a subprocess; (process, URL it printed)."""
    p = subprocess.Popen([sys.executable, "-m", "cinegen_app.cli", "serve", "robots/fourbar.raff", *more,
                          "--port", "0"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    url = None
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end:
        line = p.stdout.readline()
        if not line:
            break
        m = re.search(r"(http://127\.0\.0\.1:\d+/)", line)
        if m and "CINEGEN" in line:
            url = m.group(1)
            break
    return p, url


def stop(p) -> None:
    if p.poll() is None:
        p.kill()
        p.wait()


def test_sigint_stops_cleanly_with_status_0():
    """Truth: the CLI contract: Ctrl-C stops the app (threads joined) and the exit status is 0."""
    p, url = start_fourbar()
    try:
        assert url, p.stderr.read() if p.poll() is not None else "no URL printed"
        port = int(url.rsplit(":", 1)[1].strip("/"))
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            pass  # it really listens there
        p.send_signal(signal.SIGINT)
        code = p.wait(timeout=20)
    finally:
        stop(p)
    assert code == 0, p.stderr.read()


def test_a_storm_of_signals_still_stops_cleanly():
    """Truth: the CLI contract (Ctrl-C stops cleanly, status 0) and Python's signal rules: a handler runs
    between bytecodes of the main thread, so one that takes a threading lock the main thread may
    hold (Event.set while the main thread is in Event.wait) can deadlock. Many SIGINT/SIGTERM in a
    burst (an impatient user, then a supervisor) must still end the process with status 0."""
    for attempt in range(3):
        p, url = start_fourbar()
        try:
            assert url and p.poll() is None, p.stderr.read() if p.poll() is not None else "no URL printed"
            for k in range(200):
                p.send_signal(signal.SIGINT if k % 2 == 0 else signal.SIGTERM)
                time.sleep(0.0005 * (k % 7))
                if p.poll() is not None:
                    break
            code = p.wait(timeout=20)
        finally:
            stop(p)
        assert code == 0, p.stderr.read()


def test_helpers():
    """Truth: RFC 5735 loopback ranges; a bound-and-listening port is busy for reserve_port."""
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.10")
    assert url_of("0.0.0.0", 80) == "http://127.0.0.1:80/"
    free = reserve_port("127.0.0.1", 0)
    assert 0 < free < 65536
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    try:
        with pytest.raises(OSError, match="busy"):
            reserve_port("127.0.0.1", s.getsockname()[1])
    finally:
        s.close()


#: The four-bar with a 500 mm rocker: ground 200, crank 60, coupler 180 cannot reach it.
UNCLOSABLE = ("parameters { d 150 }", "parameters { d 500 }")


def test_serve_a_file_whose_loop_cannot_close_prints_the_error_and_exits_2(tmp_path):
    """Truth: the CLI contract (a file with errors: message on stderr, exit status 2; the
    error names the loop and the residual in mm): no traceback."""
    f = tmp_path / "open.raff"
    f.write_text((REPO / "robots" / "fourbar.raff").read_text().replace(*UNCLOSABLE))
    r = subprocess.run([sys.executable, "-m", "cinegen_app.cli", "serve", str(f), "--port", "0"],
                       cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "loop 3-5" in r.stderr and " mm" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr, r.stderr


def test_settle_gc_freezes_what_start_up_built():
    """Truth: the interpreter's gc module: after settle_gc the objects alive at that point sit in
    the permanent generation (full collections no longer scan them); a later object does not."""
    import gc

    from cinegen_app.engine.stats import settle_gc

    built = [[i] for i in range(1000)]
    try:
        settle_gc()
        frozen = gc.get_freeze_count()
        assert frozen >= len(built)
        later = [[i] for i in range(10)]
        # nothing later is frozen (another thread may still free frozen objects: never more)
        assert gc.get_freeze_count() <= frozen
        assert any(later[0] is o for o in gc.get_objects(generation=0))
    finally:
        gc.unfreeze()


def _engine_hosts(parent: int) -> set[int]:
    """Truth: the operating system's process table: the engine processes whose parent is `parent`."""
    out = set()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if ppid == parent and b"cinegen_app.engine.host" in cmd:
            out.add(int(d.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux's /proc")
def test_each_robot_engine_runs_in_a_process_of_its_own_that_ends_with_the_app():
    """`cinegen serve` (default `--engine process`): the four-bar's engine runs in an engine process,
    and, with a second robot file in the Robot dropdown, a spare one is started after it (with
    one file, none is kept: it would idle); Ctrl-C ends them with the app. `--engine thread`: none."""
    p, url = start_fourbar()
    try:
        assert url, p.stderr.read() if p.poll() is not None else "no URL printed"
        assert len(_engine_hosts(p.pid)) == 1  # the robot's
    finally:
        p.send_signal(signal.SIGINT)
        p.wait(timeout=20)
        stop(p)
    p, url = start_fourbar("robots/minidelta.raff")
    try:
        assert url, p.stderr.read() if p.poll() is not None else "no URL printed"
        deadline = time.monotonic() + 30
        while len(_engine_hosts(p.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        hosts = _engine_hosts(p.pid)
        assert len(hosts) == 2, hosts  # the robot's, and a new spare for a robot loaded later
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=20) == 0
    finally:
        stop(p)
    for pid in hosts:
        deadline = time.monotonic() + 10
        while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]
    p = subprocess.Popen([sys.executable, "-m", "cinegen_app.cli", "serve", "robots/fourbar.raff", "--port", "0",
                          "--engine", "thread"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end and "CINEGEN" not in (p.stdout.readline() or "CINEGEN"):
            pass
        assert p.poll() is None and _engine_hosts(p.pid) == set()
    finally:
        p.send_signal(signal.SIGINT)
        p.wait(timeout=20)
        stop(p)
