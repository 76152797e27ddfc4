"""Progress of a long command, by one rule for every command: stdout holds only the result (the
summary, the table, the JSON), so that it can be piped; progress goes to stderr, a bar only when
stderr is a terminal (a log file or a pipe gets plain lines, never carriage returns).

    >>> p = Progress(total=40, unit="part", desc="picking")
    >>> p.line("bin A image 0 attempt 1 removed")   # always (unless quiet), on stderr
    >>> p.advance_to(3)                             # the bar shows 3/40; it never goes back
    >>> p.close()
"""

from __future__ import annotations

import sys


def stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stderr
        return False


class Progress:
    """A bar on a terminal (tqdm, on stderr) and lines on stderr. ``quiet``: neither.
    ``bar=False``: lines only, wherever stderr goes."""

    def __init__(self, total: int, *, unit: str, desc: str, quiet: bool = False, bar: bool = True):
        self.quiet = quiet
        self.n = 0
        self._bar = None
        if not quiet and bar and stderr_is_terminal():
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit=unit, desc=desc, file=sys.stderr, leave=False)

    @property
    def has_bar(self) -> bool:
        return self._bar is not None

    def line(self, text: str, *, always: bool = False) -> None:
        """One line on stderr (above the bar, which is redrawn below it); ``always``: also when
        quiet (warnings)."""
        if self.quiet and not always:
            return
        if self._bar is not None:
            self._bar.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)

    def advance_to(self, n: int) -> None:
        """Sets the count to ``n`` if that is more: the bar only ever moves forwards."""
        if n <= self.n:
            return
        self.n = n
        if self._bar is not None:
            self._bar.n = n
            self._bar.refresh()

    def update(self, k: int = 1) -> None:
        self.advance_to(self.n + k)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
