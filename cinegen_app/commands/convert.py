"""`cinegen import` and `cinegen export` for any robot file (RAFF, URDF, xacro), and `cinegen export` of a
recording (.mcap) as CSV."""

from __future__ import annotations

import sys
from pathlib import Path

from ..raff.errors import RaffError

__all__ = ["import_main", "export_main", "export_csv_main", "xacro_args"]


def xacro_args(args) -> dict[str, str]:
    from ..loading import parse_xacro_args

    return parse_xacro_args(getattr(args, "xacro_arg", None))


def _write(text: str, output: str | None) -> None:
    if output is None:
        sys.stdout.write(text)
    else:
        Path(output).write_text(text, encoding="utf-8")


def import_main(args) -> int:
    """ROBOT.urdf|.xacro -> RAFF text (stdout, or -o FILE); meshes are referenced, not copied."""
    from ..loading import load_robot
    from ..raff.writer import write_raff

    try:
        doc = load_robot(args.file, xacro_args(args))
    except (RaffError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    for w in doc.warnings:
        print(w, file=sys.stderr)
    try:
        text = write_raff(doc)
        _write(text, args.output)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


def export_main(args) -> int:
    """ROBOT.raff (or .urdf/.xacro) -> URDF text of one robot's tree (stdout, or -o FILE)."""
    src = Path(args.file)
    if src.suffix.lower() == ".mcap":
        # recordings are exported by the recording tools; nothing here reads .mcap files yet
        print(f"error: {src}: exporting recordings (.mcap) is not available in this version", file=sys.stderr)
        return 2
    from ..loading import load_robot
    from ..urdf.export import document_to_urdf

    try:
        doc = load_robot(src, xacro_args(args))
        folder = Path(args.output).resolve().parent if args.output else Path.cwd()
        text, warnings = document_to_urdf(doc, getattr(args, "robot", None), folder)
    except (RaffError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    for w in doc.warnings + warnings:
        print(w, file=sys.stderr)
    try:
        _write(text, args.output)
    except OSError as e:
        print(f"error: {args.output}: {e.strerror or e}", file=sys.stderr)
        return 1
    return 0


def export_csv_main(args) -> int:
    """The CLI entry: `cinegen export FILE.mcap --csv OUT.csv`."""
    import sys

    from ..record.csv_export import export_csv
    from ..record.reader import RecordingError

    if not args.csv:
        print("cinegen export: a recording exports with --csv OUT.csv", file=sys.stderr)
        return 2
    from ..scene.progress import progress, show_in_terminal

    show_in_terminal()
    try:
        with progress(None, f"Exporting {args.file}"):  # the terminal shows a long export
            rows = export_csv(args.file, args.csv)
    except (RecordingError, ValueError, OSError) as exc:
        print(f"cinegen export: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {rows} rows to {args.csv}")
    return 0
