"""Names that become folder names: a scene's ``name``, a sweep's ``name``.

A name from a file's content must never put output outside the folder the user chose
(``runs/`` for `sphfluid run`, the working directory for `sphfluid sweep`). Two steps:

* :func:`problem` says why a name written in a file is refused: path separators, ``..``
  or ``.``, an absolute path or drive, NUL and other control characters, more than
  :data:`MAX_LENGTH` characters, or nothing left once made a slug.
* :func:`slug` turns an accepted name (or a file's stem) into the folder-name part:
  letters, digits, ``-``, ``_`` and ``.`` are kept, any other run of characters (spaces,
  quotes, ...) becomes one ``-``; leading dots and dashes are dropped, so a slug is never
  hidden, never ``..`` and never an option.

:func:`inside` is the last line of defence where a folder is made: the resolved path
must lie inside the resolved root.
"""

from __future__ import annotations

import re
from pathlib import Path

#: longest name accepted; a run folder adds ``-3d-YYYYmmdd-HHMMSS-N`` and file systems allow 255 bytes
MAX_LENGTH = 64

_KEEP = re.compile(r"[^A-Za-z0-9._-]+")


def problem(name: str) -> str | None:
    """Why ``name`` cannot name an output folder, or None if it can."""
    if not name.strip():
        return "must not be empty"
    if "\x00" in name:
        return "must not contain a NUL character"
    if any(ord(c) < 32 or ord(c) == 127 for c in name):
        return "must not contain control characters (newlines, tabs, ...)"
    if "/" in name or "\\" in name:
        return (f"must not contain a path separator ('/' or '\\'), got {name!r}; the run folder is chosen "
                "with --out")
    if name.strip() in (".", ".."):
        return f"must not be {name.strip()!r}"
    if ".." in name:
        return f"must not contain '..', got {name!r}"
    if re.match(r"^[A-Za-z]:", name):
        return f"must not be a drive path, got {name!r}"
    if len(name) > MAX_LENGTH:
        return f"is {len(name)} characters long; at most {MAX_LENGTH} are allowed"
    if not slug(name, fallback=""):
        return f"has no letters or digits to name a folder with, got {name!r}"
    return None


def slug(name: str, fallback: str = "scene") -> str:
    """The folder-safe form of ``name`` (see the module docstring); ``fallback`` if nothing is left."""
    text = _KEEP.sub("-", name.replace("\x00", ""))
    text = re.sub(r"\.{2,}", ".", text).lstrip(".-").rstrip(".-")
    return text[:MAX_LENGTH].rstrip(".-") or fallback


def inside(path: Path, root: Path) -> bool:
    """True if ``path`` resolves to a place inside ``root`` (or ``root`` itself)."""
    try:
        Path(path).resolve().relative_to(Path(root).resolve())
    except ValueError:
        return False
    return True
