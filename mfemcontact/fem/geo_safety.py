"""Refuse gmsh ``.geo`` scripts that could run commands or touch files, before gmsh reads them.

A ``.geo`` file is a program: ``SystemCall``, ``Shell`` and ``OnelabRun`` run
commands, ``Exit`` ends the process, ``Save``/``Print``/``Printf(...) > file``,
``CreateDir``, ``DeleteFile``, ``RenameFile`` write or delete files, ``Solver.*``
options name executables.  A scene that points at such a script is refused
(``InputError``), so sharing a scene never runs a command on someone else's machine.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..errors import InputError

#: .geo commands that run programs, end the process, or write/delete files: refused
FORBIDDEN_GEO = ("SystemCall", "NonBlockingSystemCall", "Shell", "OnelabRun", "OnelabAction",
                 "Exit", "CreateDir", "DeleteFile", "RenameFile", "Save", "Print", "Solver.")
_FORBIDDEN_RE = re.compile(r"(?<![A-Za-z0-9_])(" + "|".join(re.escape(w) for w in FORBIDDEN_GEO
                                                            if not w.endswith("."))
                           + r")(?![A-Za-z0-9_])|(?<![A-Za-z0-9_])(Solver)\s*\.")
_PRINTF_TO_FILE = re.compile(r"Printf\s*\((?:[^;\"]|\"(?:[^\"\\]|\\.)*\")*\)\s*>")
#: files Merge reads as data, not as a script
_DATA_SUFFIXES = (".msh", ".step", ".stp", ".brep", ".iges", ".igs", ".stl", ".vtk", ".med",
                  ".unv", ".inp", ".bdf", ".nas", ".ply", ".off", ".obj", ".xao")
_INCLUDE_RE = re.compile(r"(?<![A-Za-z0-9_])(Include|Merge)\s*(\"[^\"]*\"|[^;]*)")


def check_geo_safe(path: str | os.PathLike, field_name: str = "geometry.file", _seen=None) -> None:
    """Refuse a ``.geo`` script that could run a command or touch files (before gmsh reads it).

    Scans the raw text (comments included: a mention in a comment is refused too,
    which errs on the safe side) of the script and of every ``Include``/``Merge``d
    ``.geo``; an ``Include``/``Merge`` whose path is not a literal string cannot
    be checked and is refused.  Raises ``InputError`` naming the file, line and word.
    """
    path = Path(path).resolve()
    _seen = set() if _seen is None else _seen
    if path in _seen:
        return
    _seen.add(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputError(field_name, str(path), f"cannot be read ({exc.strerror})") from None

    def line_of(pos):
        return text.count("\n", 0, pos) + 1

    m = _FORBIDDEN_RE.search(text)
    if m:
        raise InputError(field_name, str(path),
                         f"line {line_of(m.start())} uses '{m.group(1) or 'Solver.'}', which can run commands "
                         f"or write files; refused before gmsh reads the script (not allowed: "
                         f"{', '.join(FORBIDDEN_GEO)})")
    m = _PRINTF_TO_FILE.search(text)
    if m:
        raise InputError(field_name, str(path),
                         f"line {line_of(m.start())}: Printf(...) > file writes a file; refused")
    for m in _INCLUDE_RE.finditer(text):
        arg = m.group(2).strip()
        if not (arg.startswith('"') and arg.endswith('"') and len(arg) >= 2):
            raise InputError(field_name, str(path),
                             f"line {line_of(m.start())}: {m.group(1)} of a computed path "
                             f"({arg[:40]!r}) cannot be checked; use a literal \"file\"")
        inc = (path.parent / arg[1:-1]).resolve()
        # Include always parses the file as a script; Merge does for anything but mesh/CAD data
        if m.group(1) == "Include" or inc.suffix.lower() not in _DATA_SUFFIXES:
            if not inc.is_file():
                raise InputError(field_name, str(path),
                                 f"line {line_of(m.start())}: {m.group(1)} {arg}: no such file")
            check_geo_safe(inc, field_name, _seen)
