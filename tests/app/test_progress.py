"""Progress of long operations: seen by a real websocket client and in the terminal log.

Truths: the client's mirror of the GUI (the caption and bar appear, follow `update`, and
disappear when the block ends, also on an exception), the log records (rate-limited)."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import viser

import polling
from cinegen_app.client import Client
from cinegen_app.scene import progress as P


@pytest.fixture()
def served():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        with Client.connect(f"http://127.0.0.1:{server.get_port()}") as cl:
            cl.wait_for_scene()
            yield server, cl
    finally:
        server.stop()


def bars(cl):
    return [g for g in cl.gui_components() if g.kind == "progress_bar"]


def captions(cl, label):
    return [g.text for g in cl.gui_components() if g.kind == "markdown" and label in g.text]


def test_progress_appears_follows_and_disappears(served):
    """Truth: the client's GUI: a caption "n of m" and a bar at 100 n / m while running,
    neither after the block."""
    server, cl = served
    with P.progress(server, "Loading meshes", total=4, show_after=0.0) as p:
        polling.wait_until(lambda: bars(cl) and captions(cl, "Loading meshes"), 5, "progress shown")
        assert bars(cl)[0].props.get("animated") is False
        for k in range(1, 5):
            time.sleep(P.PAGE_PERIOD_S + 0.02)
            p.update(k, text=f"file {k}")
            polling.wait_until(lambda: any(f"{k} of 4" in c and f"file {k}" in c
                                           for c in captions(cl, "Loading meshes")), 5, f"{k} of 4")
            polling.wait_until(lambda: abs(float(bars(cl)[0].value) - 25.0 * k) < 1e-9, 5, f"bar at {25 * k} %")
    polling.wait_until(lambda: not bars(cl) and not captions(cl, "Loading meshes"), 5, "progress removed")


def test_unknown_total_is_an_animated_bar_and_errors_take_it_down(served):
    """Truth: the client's GUI: no total -> a striped, animated full bar; an exception inside
    the block propagates and still removes the display."""
    server, cl = served
    with pytest.raises(RuntimeError, match="boom"):
        with P.progress(server, "Preparing the solver", show_after=0.0):
            polling.wait_until(lambda: bars(cl), 5, "bar shown")
            assert bars(cl)[0].props.get("animated") is True
            raise RuntimeError("boom")
    polling.wait_until(lambda: not bars(cl), 5, "bar removed after the error")


def test_short_operations_show_nothing_in_the_page(served):
    """Truth: the client's GUI: a block shorter than show_after never shows a bar; a longer
    one shows it after show_after."""
    server, cl = served
    with P.progress(server, "Quick", show_after=0.5):
        pass
    time.sleep(0.8)
    assert not bars(cl)
    with P.progress(server, "Slow", show_after=0.2):
        polling.wait_until(lambda: bars(cl), 5, "bar of the slow operation")
    polling.wait_until(lambda: not bars(cl), 5, "bar removed")


def test_terminal_lines_are_rate_limited(caplog):
    """Truth: the log records: a start line, at most one line per LOG_PERIOD_S however often
    update() is called, and a final line with the duration."""
    caplog.set_level(logging.INFO, logger="cinegen.progress")
    t0 = time.monotonic()
    with P.progress(None, "Exporting", total=1000) as p:
        k = 0
        while time.monotonic() - t0 < 1.2:
            k += 1
            p.update(k % 1000)
            time.sleep(0.001)
    elapsed = time.monotonic() - t0
    msgs = [r.getMessage() for r in caplog.records if r.name == "cinegen.progress"]
    assert msgs[0] == "Exporting ..."
    assert msgs[-1].startswith("Exporting done in ")
    middle = msgs[1:-1]
    assert 1 <= len(middle) <= elapsed / P.LOG_PERIOD_S + 1
    assert all(" of 1000" in m for m in middle)


def test_a_command_line_without_logging_prints_its_progress():
    """Truth: the stderr of a fresh interpreter (no logging set up, as `cinegen export`): after
    `show_in_terminal()` an operation prints its start and its end with the duration; without it
    Python's last-resort handler prints nothing below WARNING."""
    code = ("from cinegen_app.scene.progress import progress, show_in_terminal\n"
            "{setup}\n"
            "with progress(None, 'Exporting x.mcap'):\n    pass\n")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    shown = subprocess.run([sys.executable, "-c", code.format(setup="show_in_terminal()")],
                           capture_output=True, text=True, env=env, timeout=60)
    silent = subprocess.run([sys.executable, "-c", code.format(setup="pass")],
                            capture_output=True, text=True, env=env, timeout=60)
    assert shown.returncode == 0 and silent.returncode == 0, shown.stderr + silent.stderr
    assert "Exporting x.mcap ..." in shown.stderr and "Exporting x.mcap done in" in shown.stderr
    assert "Exporting" not in silent.stderr
