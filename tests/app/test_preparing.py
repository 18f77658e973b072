"""The server's solver preparation: progress on the stream and in the page, taken down when ready.

Truths: the phases `engine.prepare` reports (its own progress calls, recorded independently),
and the GUI a headless client receives from a real viser server."""

from __future__ import annotations

import io
import re

import viser

from cinegen_app.client import Client
from cinegen_app.engine.prepare import prepare
from cinegen_app.scene.preparing import Preparation


def test_progress_goes_to_the_stream_and_the_page_and_is_removed_when_ready():
    phases = []
    prepare(lambda done, total, label: phases.append((done, total, label)))
    assert phases[-1][0] == phases[-1][1]  # the last call says done == total
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        stream = io.StringIO()
        prep = Preparation(stream)
        prep.show_in(server)  # before start: shown from the first phase on
        with Client.connect(f"http://127.0.0.1:{server.get_port()}") as c:
            c.wait_for(lambda: any("preparing solver…" in str(t) for t in c.gui_texts()), timeout=10,
                       what="the preparation line")
            prep.start()
            seconds = prep.wait()
            c.wait_for(lambda: not any("preparing solver" in str(t) for t in c.gui_texts()), timeout=10,
                       what="the preparation line removed")
        assert seconds is not None and seconds >= 0 and prep.error is None
        text = stream.getvalue()
        # every phase is announced with its count; the order may differ from the first run's
        # (a phase another process holds, e.g. a parallel test's server, comes after the others)
        total = phases[-1][1]
        shown = re.findall(rf"preparing solver… (\d+)/{total} (.+)", text)
        # (a phase found taken is announced again when it is waited for)
        assert {label for _, label in shown} == {label for _, _, label in phases[:-1]}
        assert {int(k) for k, _ in shown} == set(range(total))
        assert "solver ready" in text
    finally:
        server.stop()
