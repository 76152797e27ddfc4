#!/usr/bin/env python3
"""docs/messages.md's per-type sections, generated from lcmtypes/*.lcm.

Each `## \`TYPE\`` section keeps its heading and its hand-written "Channel:" line (who sends it to
whom is not in the .lcm file); the rest, the type's description, its field table and its
constants, is made here from the .lcm file's comments. A comment that wraps onto following
comment-only lines (aligned under it) belongs to the field or constant above it. Everything
outside the type sections (the introduction, the lockstep protocol) is left as it is.

    python scripts/messages_doc.py            rewrite docs/messages.md
    python scripts/messages_doc.py --check    exit 1 (and say which types) if it is stale
"""

from __future__ import annotations

import argparse
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
ENTRY = re.compile(r"^(\s*)(const\s+)?([\w.]+)\s+(\w+(?:\[\w+\])?)\s*(?:=\s*([^;]+))?;\s*(?://\s?(.*))?$")


def parse_lcm(text: str) -> tuple[str, str, list[dict]]:
    """(type name, description, entries): entries are fields and constants with their comments."""
    lines = text.splitlines()
    desc, name, body, i = [], None, [], 0
    for i, line in enumerate(lines):
        s = line.strip()
        if s.startswith("struct "):
            name = s.split()[1]
            break
        if s.startswith("//"):
            desc.append(s[2:].strip())
        elif s and not s.startswith("package"):
            desc = []  # only the comment right above the struct describes it
    if name is None:
        raise ValueError("no struct in the .lcm file")
    entries: list[dict] = []
    last = None  # the entry a wrapped comment continues, and the column its comment starts at
    for line in lines[i + 1:]:
        s = line.strip()
        if s in ("{", "}") or not s:
            last = None
            continue
        if s.startswith("//"):
            col = line.index("//")
            if last is not None and col == last[1]:
                last[0]["doc"] = (last[0]["doc"] + " " + s[2:].strip()).strip()
            else:
                last = None  # a comment of its own (a group heading): not in the tables
            continue
        m = ENTRY.match(line)
        if not m:
            raise ValueError(f"{name}: cannot read the line {line!r}")
        e = {"const": bool(m.group(2)), "type": m.group(3), "name": m.group(4),
             "value": (m.group(5) or "").strip(), "doc": (m.group(6) or "").strip()}
        entries.append(e)
        last = (e, line.index("//")) if "//" in line else None
    return name, " ".join(d for d in desc if d), entries


def section_body(desc: str, entries: list[dict]) -> str:
    out = [desc, "", "| field | type | meaning (unit, frame) |", "|---|---|---|"]
    out += [f"| `{e['name']}` | `{e['type']}` | {e['doc']} |" for e in entries if not e["const"]]
    consts = [f"`{e['name']} = {e['value']}`" + (f" ({e['doc']})" if e["doc"] else "") for e in entries if e["const"]]
    if consts:
        out += ["", "Constants: " + "; ".join(consts) + "."]
    return "\n".join(out) + "\n"


def regenerate(doc: str, lcm_dir: pathlib.Path) -> tuple[str, list[str]]:
    """The document with every type section's body regenerated, and the types whose body changed."""
    types = {}
    for path in sorted(lcm_dir.glob("*.lcm")):
        name, desc, entries = parse_lcm(path.read_text(encoding="utf-8"))
        types[name] = section_body(desc, entries)
    parts = re.split(r"(?m)^(## .*\n)", doc)
    changed, seen = [], set()
    for k in range(1, len(parts), 2):
        m = re.match(r"## `(\w+)`", parts[k])
        if not m:
            continue
        name = m.group(1)
        if name not in types:
            raise ValueError(f"docs/messages.md: section {name} has no lcmtypes/{name}.lcm")
        seen.add(name)
        body = parts[k + 1]
        channel = re.match(r"\n(Channel: .*\n)\n", body)
        if not channel:
            raise ValueError(f"docs/messages.md: section {name} has no 'Channel:' line under its heading")
        new = "\n" + channel.group(1) + "\n" + types[name] + ("\n" if k + 2 < len(parts) else "")
        if new != body:
            changed.append(name)
        parts[k + 1] = new
    missing = sorted(set(types) - seen)
    if missing:
        raise ValueError(f"docs/messages.md: no section for {', '.join(missing)} (add '## `TYPE`' and a Channel: line)")
    return "".join(parts), changed


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="only say whether docs/messages.md is up to date")
    p.add_argument("--doc", default=str(ROOT / "docs" / "messages.md"))
    p.add_argument("--lcmtypes", default=str(ROOT / "lcmtypes"))
    args = p.parse_args(argv)
    doc = pathlib.Path(args.doc)
    new, changed = regenerate(doc.read_text(encoding="utf-8"), pathlib.Path(args.lcmtypes))
    if args.check:
        if changed:
            print(f"{doc}: stale sections: {', '.join(changed)} (run python scripts/messages_doc.py)")
            return 1
        print(f"{doc}: up to date")
        return 0
    if changed:
        doc.write_text(new, encoding="utf-8")
    print(f"{doc}: {'rewrote ' + ', '.join(changed) if changed else 'up to date'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
