"""Where the installed holdsite programs are (holdsited, holdsite-sim)."""

from __future__ import annotations

import pathlib
import shutil
import sys


def exe(name: str) -> str:
    """Path of an installed holdsite executable: next to this Python first, else on PATH."""
    here = pathlib.Path(sys.executable).parent / name
    if here.exists():
        return str(here)
    found = shutil.which(name)
    if not found:
        raise FileNotFoundError(f"{name}: not found next to {sys.executable} or on PATH (pip install . builds it)")
    return found
