"""xacro files to URDF text, `$(find)` through CINEGEN's package search, errors naming the file and line.

The expansion is the `xacro` package's (`xacro.process_file`). Its `$(find NAME)` (and
`${find('NAME')}`) needs ROS (ament_index_python); here it is answered by
`packages.find_package` (`--package-path`, ROS_PACKAGE_PATH, AMENT_PREFIX_PATH, up from the
robot file), by swapping xacro's one look-up function for the time of an expansion (xacro
offers no other way to set it). The PyPI xacro never tells `$(dirname)` which file it is in;
the same swap of its `eval_extension` gives it the file being processed, as ROS 1's xacro
does. `$(dirname)`, `$(arg NAME)`, `$(env)` and `$(optenv)` are otherwise xacro's own.

xacro parses with minidom, which keeps no line numbers, and its errors name no line. For a
package that is not found and an undefined `$(arg NAME)`, the file being processed (xacro's
file stack, the file of the macro being instantiated first) is searched for the
substitution's text to give its line and column; written by hand, since neither xacro nor
xacrodoc reports where a substitution is.
"""

from __future__ import annotations

import os
import re
import threading
from pathlib import Path

from ..errors import RaffError
from .packages import PackageNotFound, find_package

__all__ = ["expand_xacro", "expand_xacro_files", "locate_text"]

_XACRO_LOCK = threading.Lock()  # xacro expands with module-level state: one file at a time


def expand_xacro(path: str | os.PathLike, args: dict[str, str] | None = None) -> str:
    """The URDF text a xacro file expands to with `name:=value` arguments (RaffError on failure)."""
    return expand_xacro_files(path, args)[0]


def expand_xacro_files(path: str | os.PathLike, args: dict[str, str] | None = None) -> tuple[str, list[str]]:
    """(URDF text, the files it was expanded from: the xacro file, then what it included)."""
    import xacro
    from xacro import substitution_args

    path = Path(path)
    start = path.absolute().parent

    def find(name: str) -> str:
        found = find_package(str(name), start)
        if found is None:
            raise PackageNotFound(str(name), start)
        return str(found)

    original_extension = xacro.eval_extension

    def extension(text: str) -> str:  # $(dirname) needs the file being processed, as in ROS 1's xacro
        xacro.substitution_args_context["filename"] = (xacro.filestack or [None])[-1]
        return original_extension(text)

    with _XACRO_LOCK:
        saved = substitution_args._eval_find, substitution_args._eval_dict.get("find")
        substitution_args._eval_find = substitution_args._eval_dict["find"] = find
        xacro.eval_extension = extension
        try:
            text = xacro.process_file(str(path), mappings=dict(args or {})).toprettyxml(indent="  ")
            return text, [str(path), *(str(f) for f in xacro.all_includes if str(f) != str(path))]
        except Exception as e:  # xacro raises XacroException, XML errors, NameError...: all bad input
            raise _error(xacro, path, e) from None
        finally:
            substitution_args._eval_find, substitution_args._eval_dict["find"] = saved
            xacro.eval_extension = original_extension
            xacro.substitution_args_context.pop("filename", None)
            try:  # xacro keeps a global file stack for its error messages
                xacro.init_stacks(None)
            except Exception:
                pass


def _error(xacro, path: Path, e: Exception) -> RaffError:
    inner = getattr(e, "exc", None) or e  # XacroException wraps what failed
    files = _candidate_files(xacro, path)
    if isinstance(inner, PackageNotFound):
        name = re.escape(inner.name)
        where = locate_text(files, rf"\$\(\s*find\s+{name}\s*\)|find\(\s*['\"]{name}['\"]\s*\)")
        return _at(where, files, f"xacro: $(find {inner.name}): package {inner.name!r} not found "
                                 f"(searched {inner.places})")
    from xacro.substitution_args import ArgException
    if isinstance(inner, ArgException) and inner.args:
        name = str(inner.args[0])
        where = locate_text(files, rf"\$\(\s*arg\s+{re.escape(name)}\s*\)")
        return _at(where, files, f"xacro: $(arg {name}): argument {name!r} is not defined "
                                 f"(give it with --xacro-arg {name}:=VALUE, or declare <xacro:arg name=\"{name}\">)")
    msg = str(e) or type(e).__name__
    return _at(None, files, f"xacro: {msg}")


def _at(where, files: list[str], message: str) -> RaffError:
    if where is not None:
        file, line, col, text = where
        return RaffError(message, file, line, col, text)
    return RaffError(message, files[0], 0, 0)


def _candidate_files(xacro, path: Path) -> list[str]:
    """The files where a failing substitution may be written, most likely first: the file of each
    macro being instantiated (innermost first), the file stack (the current file first), the
    files included so far, the robot file."""
    out: list[str] = []
    for m in reversed(getattr(xacro, "macrostack", None) or []):
        try:
            out.append(m.history[-1][-1])
        except (AttributeError, IndexError):
            pass
    out += list(reversed(getattr(xacro, "filestack", None) or []))
    out += list(getattr(xacro, "all_includes", None) or [])
    out.append(str(path))
    seen: list[str] = []
    for f in out:
        if f and f not in seen:
            seen.append(str(f))
    return seen


def locate_text(files: list[str], pattern: str):
    """(file, line, column, text) of the first match of `pattern` in `files`, or None."""
    rx = re.compile(pattern)
    for f in files:
        try:
            text = Path(f).read_text(encoding="utf-8", errors="replace")
        except OSError:
            continue
        m = rx.search(text)
        if m is not None:
            line = text.count("\n", 0, m.start()) + 1
            col = m.start() - (text.rfind("\n", 0, m.start()) + 1) + 1
            return f, line, col, text
    return None
