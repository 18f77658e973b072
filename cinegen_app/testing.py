"""Test harness: `cinegen serve` as a background subprocess (for scripts, tests and benchmarks)."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from typing import Any, Sequence

from .client import Client, ClientError


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (bind to port 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class ServerProcess:
    """``cinegen serve FILE... --host 127.0.0.1 --port P`` in the background, for scripts, tests, benchmarks.

    Ready when the server printed its URL and a client gets a scene with at least one robot, and
    (``compiled``, the default) once it reported every engine compiled ("CINEGEN solver compiled":
    until then its solver runs as plain Python). ``startup`` bounds the wait for the URL and the
    scene; the compilation, which takes minutes on a new machine, is waited for as long as the
    server runs, up to ``compile_timeout``.
    ``stop()`` sends SIGINT (Ctrl-C) and kills after ``grace`` seconds. ``lines`` holds its output.
    Usable as a context manager. ``program`` replaces ``python -m cinegen_app.cli`` (e.g. an
    installed ``cinegen`` script); ``env`` replaces the environment.
    """

    def __init__(
        self,
        files: Sequence[Any] = (),
        port: int | None = None,
        rate: float | None = None,
        startup: float = 60.0,
        extra_args: Sequence[str] = (),
        cwd: Any = None,
        program: Sequence[str] | None = None,
        env: dict[str, str] | None = None,
        compiled: bool = True,
        compile_timeout: float = 900.0,
    ) -> None:
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        program = list(program) if program is not None else [sys.executable, "-m", "cinegen_app.cli"]
        cmd = [*program, "serve", *map(str, files), "--host", "127.0.0.1", "--port", str(self.port)]
        if rate is not None:
            cmd += ["--rate", str(rate)]
        self.cmd = cmd + list(extra_args)
        env = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            self.cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, start_new_session=True
        )
        self.lines: list[str] = []
        self._url_seen = threading.Event()
        self._compiled_seen = threading.Event()
        self._drain = threading.Thread(target=self._read, name="cinegen-serve-output", daemon=True)
        self._drain.start()
        try:
            self._wait_ready(startup)
            if compiled:
                self.wait_compiled(compile_timeout)
        except BaseException:
            self.stop()
            raise

    def _read(self) -> None:
        assert self.proc.stdout is not None
        pat = re.compile(rf"CINEGEN serving .* at http://[^\s]*:{self.port}\b")  # the app is ready
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            if pat.search(line):
                self._url_seen.set()
            elif line.startswith("CINEGEN solver compiled"):
                self._compiled_seen.set()

    @property
    def output(self) -> str:
        return "\n".join(self.lines[-200:])

    def alive(self) -> bool:
        return self.proc.poll() is None

    def _wait_ready(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not self._url_seen.wait(0.1):
            if not self.alive():
                raise ClientError(f"`{' '.join(self.cmd)}` exited with {self.proc.returncode}:\n{self.output}")
            if time.monotonic() > deadline:
                raise ClientError(f"`{' '.join(self.cmd)}` printed no URL within {timeout} s:\n{self.output}")
        while True:  # the URL is printed when viser listens; wait for a complete scene
            try:
                with Client.connect(self.url, timeout=5) as c:
                    c.wait_for_scene(10)
                    if c.robots():
                        return
            except ClientError:
                pass
            if not self.alive():
                raise ClientError(f"`{' '.join(self.cmd)}` exited with {self.proc.returncode}:\n{self.output}")
            if time.monotonic() > deadline:
                raise ClientError(f"{self.url} never served a scene with robots:\n{self.output}")
            time.sleep(0.2)

    @property
    def compiled(self) -> bool:
        """The server said every engine runs compiled."""
        return self._compiled_seen.is_set()

    def wait_compiled(self, timeout: float = 900.0) -> None:
        """Wait (while the server runs) for its "CINEGEN solver compiled" line."""
        deadline = time.monotonic() + timeout
        while not self._compiled_seen.wait(0.2):
            if not self.alive():
                raise ClientError(f"`{' '.join(self.cmd)}` exited with {self.proc.returncode}:\n{self.output}")
            if time.monotonic() > deadline:
                raise ClientError(f"`{' '.join(self.cmd)}` did not compile its solver within {timeout} s:\n{self.output}")

    def stop(self, grace: float = 10.0) -> int | None:
        """Ctrl-C, wait up to ``grace`` s, then SIGKILL. Returns the exit status."""
        if self.alive():
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(grace)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self._drain.join(timeout=2)
        return self.proc.returncode

    def __enter__(self) -> "ServerProcess":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()
