"""The rooms of docs/architecture.md and what each may include, checked on the source tree: the
core never includes the sim, the sim and the cell server never include a controller header, the
vision includes nothing of the controller, io, mf or transport, and the executive knows its tasks
only as tasks (no vision header)."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
INCLUDE = re.compile(r'#include\s+[<"](holdsite/[^>"]+)[>"]')
# room -> the rooms of holdsite/ headers it may include (the generated messages are holdsite/*_t.hpp)
ALLOWED = {
    "vision": {"base", "vision"},
    "io": {"base", "vision", "io"},
    "mf": {"base", "mf"},
    "transport": {"base", "transport", "msg"},
    "control": {"base", "vision", "transport", "control", "msg"},
    "sim": {"base", "sim", "transport", "msg"},
}


def header_room(name: str) -> str:
    parts = name.split("/")
    if len(parts) == 2:
        return "msg" if parts[1].endswith("_t.hpp") else "base"
    return parts[1]


def sources(room: str) -> list[Path]:
    if room == "sim":
        files = list((ROOT / "sim").rglob("*.[ch]pp"))
    else:
        files = list((ROOT / "src" / room).glob("*.[ch]pp")) + list((ROOT / "include" / "holdsite" / room).glob("*.hpp"))
    if not files:
        pytest.skip(f"no sources for room {room} (not a source checkout)")
    return files


@pytest.mark.parametrize("room", sorted(ALLOWED))
def test_room_includes_only_what_it_may(room):
    bad = []
    for f in sources(room):
        for name in INCLUDE.findall(f.read_text()):
            if header_room(name) not in ALLOWED[room]:
                bad.append(f"{f.relative_to(ROOT)} includes {name}")
    assert not bad, "\n".join(bad)


def test_executive_knows_no_vision():
    text = (ROOT / "include" / "holdsite" / "control" / "executive.hpp").read_text()
    assert not [n for n in INCLUDE.findall(text) if header_room(n) == "vision" or "vision_task" in n]
