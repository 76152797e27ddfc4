"""Rewrites one marked section of ``docs/results.md``, leaving every other byte of the file alone.

A section is the text between ``<!-- BEGIN name -->`` and ``<!-- END name -->`` (each on a line
of its own). Other people's sections of the same file are never touched: if the markers are
missing, the section is appended at the end; if the file is missing, it is created with a title.
"""

from __future__ import annotations

import os
import re

TITLE = "# Results\n\nMeasured figures of holdsite's experiments, each with the command that regenerates it.\n"


def markers(name: str) -> tuple[str, str]:
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise ValueError(f"section name {name!r}: use letters, digits, '_', '.', '-'")
    return f"<!-- BEGIN {name} -->", f"<!-- END {name} -->"


def replace_section(text: str, name: str, body: str) -> str:
    """``text`` with section ``name`` replaced by ``body`` (or appended)."""
    begin, end = markers(name)
    block = f"{begin}\n{body.strip()}\n{end}"
    pattern = re.compile(rf"^{re.escape(begin)}[ \t]*\n.*?^{re.escape(end)}[ \t]*$", re.S | re.M)
    found = pattern.findall(text)
    if len(found) > 1:
        raise ValueError(f"section {name!r} appears {len(found)} times; fix the file by hand")
    if found:
        return pattern.sub(lambda _m: block, text, count=1)
    if begin in text or end in text:
        raise ValueError(f"section {name!r} has an unmatched marker; fix the file by hand")
    sep = "" if text.endswith("\n\n") or not text else ("\n" if text.endswith("\n") else "\n\n")
    return f"{text}{sep}{block}\n"


def write_section(path: str | os.PathLike, name: str, body: str) -> None:
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except FileNotFoundError:
        text = TITLE
    new = replace_section(text, name, body)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(new)
    os.replace(tmp, path)
