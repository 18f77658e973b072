"""`cinegen replay FILE.mcap`: a recorded session replayed in the browser, with its timeline (and, with
`--driver`, sent again to a robot)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ..scene.replay.player import Replay


def main(args) -> int:
    """The CLI entry: open the recording, serve the replay until Ctrl-C."""
    import signal

    import viser

    from ..record.reader import RecordingError, open_recording
    from .serve import EXIT_BAD_FILE, EXIT_BUSY_PORT, PortBusy, reserve_port, url_of

    try:
        rec = open_recording(args.file)
    except (RecordingError, OSError) as exc:
        print(f"cinegen replay: {exc}", file=sys.stderr)
        return EXIT_BAD_FILE
    if not rec.robots:
        print(f"cinegen replay: {args.file}: no robot attached to this recording", file=sys.stderr)
        return EXIT_BAD_FILE
    if rec.truncated:
        print(f"warning: {args.file} is truncated ({rec.problem}); replaying what it holds", file=sys.stderr)
    host = getattr(args, "host", "127.0.0.1")
    try:
        port = reserve_port(host, int(args.port))
    except (PortBusy, OSError) as exc:
        print(f"cinegen replay: {exc}", file=sys.stderr)
        return EXIT_BUSY_PORT
    server = viser.ViserServer(host=host, port=port, verbose=False)
    stop: list = []
    replay = None
    try:
        from ..scene.replay.robots import ReplayError
        try:
            replay = Replay(server, rec, args)
        except ReplayError as exc:
            print(f"cinegen replay: {args.file}: {exc}", file=sys.stderr)
            return EXIT_BAD_FILE
        except Exception as exc:  # the attached robot text does not parse or assemble
            print(f"cinegen replay: {args.file}: cannot rebuild the recorded robot: {exc}", file=sys.stderr)
            return EXIT_BAD_FILE
        try:
            replay.start_robots()
        except Exception as exc:  # ZenohLinkError: bad endpoint, port busy
            print(f"cinegen replay: cannot start the robot link: {exc}", file=sys.stderr)
            return 1
        # a plain flag, polled (a handler must not take locks); Ctrl-C or SIGTERM: status 0
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda s, f: stop.append(s))
        print(f"CINEGEN replaying {Path(args.file).name} at {url_of(host, server.get_port())}", flush=True)
        while not stop:
            time.sleep(0.1)
    finally:
        if replay is not None:
            replay.close()
        server.stop()
    return 0
