"""The package imports, its command line parses (truth: the documented CLI contract), and in a
source checkout the robot library is the top-level robots/ folder (truth: the repository layout)."""

from pathlib import Path

import pytest

from cinegen_app.cli import build_parser
from cinegen_app.library import library_files, robots_dir


def test_cli_has_documented_commands():
    p = build_parser()
    args = p.parse_args(["serve", "robots/minidelta.raff", "--host", "127.0.0.1", "--port", "0", "--rate", "250"])
    assert (args.command, args.files, args.host, args.port, args.rate) == (
        "serve", ["robots/minidelta.raff"], "127.0.0.1", 0, 250.0)
    assert p.parse_args(["serve"]).host == "127.0.0.1"
    assert p.parse_args(["serve"]).engine == "process"  # each robot's engine in a process of its own
    assert p.parse_args(["serve", "--engine", "thread"]).engine == "thread"
    with pytest.raises(SystemExit):
        p.parse_args(["serve", "--engine", "fork"])
    assert p.parse_args(["check", "a.raff"]).files == ["a.raff"]
    assert p.parse_args(["sensor", "/dev/ttyS0", "--device", "magellan"]).device == "magellan"
    assert p.parse_args(["fake-device", "spaceball"]).device == "spaceball"
    with pytest.raises(SystemExit):
        p.parse_args(["fake-device", "joystick"])


def test_library_in_a_checkout_is_the_top_level_robots_folder():
    repo = Path(__file__).resolve().parents[1]
    assert robots_dir() == repo / "robots"
    assert library_files() == sorted((repo / "robots").glob("*.raff"))
    assert {p.name for p in library_files()} >= {"minidelta.raff", "panda.raff", "twoarm.raff"}
