"""docs/architecture.md stays true: its package layout lists every module and package of `cinegen_app`
with the first sentence of its own docstring, and no folder holds more than 15 modules.

Truth: the files on disk and their docstrings (read with `ast`, nothing imported). When the tree is
out of date, `python tests/test_architecture.py` prints the block to paste into the page.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "cinegen_app"
DOC = ROOT / "docs" / "architecture.md"
MAX_MODULES = 15  # per folder, __init__.py included
NAME_WIDTH = 29  # the column where the one-line job starts


def first_line(path: Path) -> str:
    """The module's job: the first sentence of its docstring's first paragraph, on one line."""
    doc = (ast.get_docstring(ast.parse(path.read_text())) or "").strip()
    if not doc:
        return ""
    para = " ".join(line.strip() for line in doc.split("\n\n")[0].splitlines())
    m = re.search(r"[.!?](?=\s|$)", para)
    return para[: m.end()] if m else para


def _entries(folder: Path) -> list[Path]:
    files = sorted(p for p in folder.glob("*.py") if p.name != "__init__.py")
    dirs = sorted(p for p in folder.iterdir() if p.is_dir() and (p / "__init__.py").exists())
    return files + dirs


def package_tree() -> str:
    """The tree as docs/architecture.md shows it."""
    lines = [f"{'cinegen_app/':<{NAME_WIDTH}}{first_line(PACKAGE / '__init__.py')}"]

    def walk(folder: Path, prefix: str) -> None:
        items = _entries(folder)
        for i, p in enumerate(items):
            last = i == len(items) - 1
            branch = "└── " if last else "├── "
            name = p.name + ("/" if p.is_dir() else "")
            doc = first_line(p / "__init__.py" if p.is_dir() else p)
            head = prefix + branch + name
            pad = NAME_WIDTH + 4 * (prefix.count("│") + prefix.count("    "))
            lines.append(f"{head:<{pad}}{doc}".rstrip())
            if p.is_dir():
                walk(p, prefix + ("    " if last else "│   "))

    walk(PACKAGE, "")
    return "\n".join(lines)


def documented_tree() -> str:
    text = DOC.read_text()
    m = re.search(r"## Package layout\n.*?```\n(cinegen_app/.*?)\n```", text, re.S)
    assert m, "docs/architecture.md has no package layout block starting with cinegen_app/"
    return m.group(1)


def test_the_package_layout_of_the_architecture_page_is_the_package():
    assert documented_tree() == package_tree(), (
        "docs/architecture.md's package layout is out of date; `python tests/test_architecture.py` "
        "prints the current one")


def test_every_module_says_its_job_in_its_first_docstring_line():
    missing = [str(p.relative_to(ROOT)) for p in PACKAGE.rglob("*.py") if not first_line(p)]
    assert missing == []


def test_no_folder_holds_more_than_15_modules():
    crowded = {str(d.relative_to(ROOT)): n for d in [PACKAGE, *PACKAGE.rglob("*")]
               if d.is_dir() and (n := len(list(d.glob("*.py")))) > MAX_MODULES}
    assert crowded == {}


if __name__ == "__main__":
    sys.stdout.write(package_tree() + "\n")
