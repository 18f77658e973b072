"""`cinegen publish FILE.mcap --out DIR`: a recorded session as a static web page."""

from __future__ import annotations

import sys


def main(args) -> int:
    """The CLI entry: `cinegen publish FILE.mcap --out DIR`."""
    from ..record.reader import RecordingError
    from ..scene.progress import show_in_terminal
    from ..scene.replay.static_page import publish

    show_in_terminal()

    try:
        index = publish(args.file, args.out)
    except (RecordingError, ValueError, OSError) as exc:
        print(f"cinegen publish: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {index.parent}/ (serve it with: python -m http.server -d {index.parent})")
    return 0
