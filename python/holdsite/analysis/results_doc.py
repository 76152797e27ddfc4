"""Rewrites one marked section of ``docs/results.md``, leaving every other byte of the file alone.

A section is the text between ``<!-- BEGIN name -->`` and ``<!-- END name -->`` (each on a line
of its own). Other people's sections of the same file are never touched: if the markers are
missing, the section is appended at the end; if the file is missing, it is created with a title.

Which file: the one a command was given (``--docs FILE``), or else the project's own
``docs/results.md``, found from the working directory up to the holdsite checkout that holds it
(``project_results``); outside a checkout a command writes no results file unless asked.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

RESULTS = os.path.join("docs", "results.md")

TITLE = "# Results\n\nMeasured figures of holdsite's experiments, each with the command that regenerates it.\n"


def project_results(start: str | os.PathLike | None = None) -> Path | None:
    """``docs/results.md`` of the holdsite checkout holding ``start`` (default: the working
    directory) or one of its parents: a folder with a pyproject.toml of the project named
    holdsite and a docs/ folder. None outside a checkout."""
    import tomllib

    here = Path(start if start is not None else os.getcwd()).resolve()
    for d in (here, *here.parents):
        meta = d / "pyproject.toml"
        if not (meta.is_file() and (d / "docs").is_dir()):
            continue
        try:
            name = tomllib.loads(meta.read_text(encoding="utf-8")).get("project", {}).get("name")
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            continue
        if name == "holdsite":
            return d / RESULTS
    return None


def results_file(docs: str | os.PathLike | None, no_docs: bool = False) -> str | None:
    """The results file a command rewrites: None with ``no_docs``; ``docs`` when given; else the
    checkout's (project_results), or None outside one."""
    if no_docs:
        return None
    if docs is not None:
        return os.fspath(docs)
    found = project_results()
    return os.fspath(found) if found is not None else None


def not_in_checkout_note(command: str) -> str:
    return (f"{command}: note: no results file rewritten: {os.getcwd()} is not in a holdsite checkout "
            f"(--docs FILE to write one)")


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
