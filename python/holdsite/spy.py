"""``holdsite spy``: a live terminal view of every LCM channel, for any terminal (no Java, no GUI).

For each channel: the message type (decoded by its LCM fingerprint among holdsite's types, or
"unknown"), message count, rate in Hz, bandwidth, and the age of the last message; for one
selected channel the decoded fields of its latest message. Keys in the live view: ↑/↓ or k/j
(or n/p) choose the channel, q quits. ``--once`` listens for ``--duration`` seconds, prints one
snapshot and exits, for scripts.
"""

from __future__ import annotations

import importlib
import json
import os
import pkgutil
import select
import sys
import time
from collections import deque
from dataclasses import dataclass, field

DEFAULT_URL = "udpm://239.255.76.67:7667?ttl=0"
RATE_WINDOW_S = 2.0


def load_types(modules=("holdsite.msg",), *, strict: bool = False) -> dict[bytes, type]:
    """Fingerprint (the first 8 bytes of an encoded message) → generated LCM class. ``strict``
    (the modules a user named with --types): a module that does not import, or holds no LCM
    type, is a ValueError naming it; otherwise it is passed over."""
    registry: dict[bytes, type] = {}
    for name in modules:
        try:
            pkg = importlib.import_module(name)
            mods = [pkg]
            if hasattr(pkg, "__path__"):
                mods += [importlib.import_module(f"{name}.{m.name}") for m in pkgutil.iter_modules(pkg.__path__)]
        except Exception as exc:  # noqa: BLE001 - any failure to import is the module's, reported by name
            if strict:
                raise ValueError(f"--types {name}: cannot import the module ({type(exc).__name__}: {exc})") from None
            continue
        found = 0
        for mod in mods:
            for obj in vars(mod).values():
                if isinstance(obj, type) and hasattr(obj, "_get_packed_fingerprint") and hasattr(obj, "decode"):
                    registry[obj._get_packed_fingerprint()] = obj
                    found += 1
        if strict and not found:
            raise ValueError(f"--types {name}: the module holds no LCM types (classes made by lcm-gen -p)")
    return registry


def open_lcm(url: str):
    import lcm

    try:
        return lcm.LCM(url)
    except (RuntimeError, OSError) as exc:
        hint = ""
        if url.startswith("udpm"):
            hint = (" — UDP multicast needs a multicast route; on a host or namespace with only loopback run "
                    "`ip link set lo up && ip route add 224.0.0.0/4 dev lo` (as root)")
        raise OSError(f"cannot open LCM at {url!r}: {exc}{hint}") from None


@dataclass
class Channel:
    name: str
    count: int = 0
    bytes: int = 0
    malformed: int = 0
    last_time: float = 0.0
    last_data: bytes = b""
    type_name: str = "?"
    recent: deque = field(default_factory=deque)  # (time, size) within RATE_WINDOW_S


class Spy:
    """Counts and decodes whatever arrives; independent of the terminal so tests can drive it."""

    def __init__(self, registry: dict[bytes, type], clock=time.monotonic):
        self.registry = registry
        self.clock = clock
        self.channels: dict[str, Channel] = {}
        self.started = clock()

    def handle(self, channel: str, data: bytes) -> None:
        now = self.clock()
        ch = self.channels.get(channel)
        if ch is None:
            ch = self.channels[channel] = Channel(channel)
        ch.count += 1
        ch.bytes += len(data)
        ch.last_time = now
        ch.last_data = bytes(data)
        ch.recent.append((now, len(data)))
        cls = self.registry.get(bytes(data[:8])) if len(data) >= 8 else None
        if cls is None:
            ch.type_name = f"unknown (fingerprint {bytes(data[:8]).hex()})" if len(data) >= 8 else f"malformed ({len(data)} bytes)"
        else:
            ch.type_name = cls.__name__
            try:
                cls.decode(data)
            except Exception:  # noqa: BLE001 - a foreign or truncated message must not stop the spy
                ch.malformed += 1
                ch.type_name = f"{cls.__name__} (malformed)"

    def rows(self) -> list[dict]:
        now = self.clock()
        out = []
        for name in sorted(self.channels):
            ch = self.channels[name]
            while ch.recent and now - ch.recent[0][0] > RATE_WINDOW_S:
                ch.recent.popleft()
            span = min(RATE_WINDOW_S, max(now - self.started, 1e-9))
            out.append({
                "channel": name,
                "type": ch.type_name,
                "count": ch.count,
                "rate_hz": len(ch.recent) / span,
                "bandwidth_Bps": sum(s for _, s in ch.recent) / span,
                "age_s": now - ch.last_time,
                "malformed": ch.malformed,
            })
        return out

    def decoded(self, channel: str):
        ch = self.channels.get(channel)
        if ch is None:
            return None
        cls = self.registry.get(ch.last_data[:8])
        if cls is None:
            return {"unknown": f"{len(ch.last_data)} bytes, fingerprint {ch.last_data[:8].hex()}"}
        try:
            return to_plain(cls.decode(ch.last_data))
        except Exception as exc:  # noqa: BLE001
            return {"malformed": f"{cls.__name__}: {exc}"}


def to_plain(msg):
    """A decoded LCM message as JSON-able values (long arrays summarised)."""
    if hasattr(msg, "__slots__"):
        return {k: to_plain(getattr(msg, k)) for k in msg.__slots__}
    if isinstance(msg, (bytes, bytearray)):
        return f"<{len(msg)} bytes>"
    if isinstance(msg, (list, tuple)):
        if len(msg) > 12:
            head = [to_plain(v) for v in msg[:4]]
            return {"len": len(msg), "first": head}
        return [to_plain(v) for v in msg]
    return msg


def _fmt_rate(v):
    return f"{v:8.1f}"


def _fmt_bw(v):
    for unit in ("B/s", "kB/s", "MB/s"):
        if v < 1000 or unit == "MB/s":
            return f"{v:7.1f} {unit}"
        v /= 1000.0


def render(rows, selected: str | None, fields, *, width=100) -> str:
    lines = [f"{'':1} {'channel':<24} {'type':<28} {'count':>8} {'Hz':>8} {'bandwidth':>12} {'age s':>7}", "-" * min(width, 92)]
    for r in rows:
        mark = ">" if r["channel"] == selected else " "
        lines.append(f"{mark} {r['channel'][:24]:<24} {r['type'][:28]:<28} {r['count']:>8} {_fmt_rate(r['rate_hz'])} "
                     f"{_fmt_bw(r['bandwidth_Bps']):>12} {r['age_s']:7.2f}")
    if not rows:
        lines.append("  (no messages yet)")
    if selected is not None and fields is not None:
        lines += ["", f"latest on {selected}:"]
        lines += ["  " + ln for ln in json.dumps(fields, indent=2, default=str).splitlines()]
    return "\n".join(lines)


def add_parser(sub) -> None:
    p = sub.add_parser("spy", help="live view of every LCM channel (rates, types, decoded fields)",
                       description=__doc__.splitlines()[0])
    p.add_argument("--lcm-url", default=os.environ.get("LCM_DEFAULT_URL", DEFAULT_URL), help=f"LCM URL (default {DEFAULT_URL})")
    p.add_argument("--once", action="store_true", help="listen for --duration seconds, print one snapshot, exit")
    p.add_argument("--duration", type=float, default=2.0, help="seconds to listen with --once (default 2)")
    p.add_argument("--channel", help="show the decoded fields of this channel's latest message")
    p.add_argument("--interval", type=float, default=0.5, help="seconds between screen refreshes (default 0.5)")
    p.add_argument("--json", action="store_true", help="with --once: print the snapshot as JSON")
    p.add_argument("--types", action="append", default=[], metavar="MODULE",
                   help="also decode the LCM types of this Python module or package (repeatable; "
                   "one that does not import or holds no LCM type is an error)")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.duration <= 0 or args.interval <= 0:
        raise ValueError("--duration and --interval must be > 0")
    registry = load_types(("holdsite.msg",))
    registry.update(load_types(args.types, strict=True))
    lc = open_lcm(args.lcm_url)
    spy = Spy(registry)
    lc.subscribe(".*", spy.handle)
    if args.once:
        end = time.monotonic() + args.duration
        while (left := end - time.monotonic()) > 0:
            lc.handle_timeout(max(1, int(left * 1000)))
        rows = spy.rows()
        fields = spy.decoded(args.channel) if args.channel else None
        if args.json:
            # Every channel's latest message (and the one asked for, null if it never came).
            latest = {name: spy.decoded(name) for name in sorted(spy.channels)}
            if args.channel:
                latest.setdefault(args.channel, None)
            print(json.dumps({"channels": rows, "latest": latest}, default=str))
        else:
            print(render(rows, args.channel, fields))
        return 0
    return _live(lc, spy, args)


def _live(lc, spy: Spy, args) -> int:
    tty = sys.stdin.isatty()
    old = None
    if tty:
        import termios
        import tty as ttymod

        old = termios.tcgetattr(sys.stdin)
        ttymod.setcbreak(sys.stdin.fileno())
    selected = args.channel
    try:
        next_draw = 0.0
        while True:
            now = time.monotonic()
            if now >= next_draw:
                rows = spy.rows()
                names = [r["channel"] for r in rows]
                if selected is None and names:
                    selected = names[0]
                sys.stdout.write("\x1b[H\x1b[2J" + f"holdsite spy — {args.lcm_url} — ↑/↓ choose channel, q quits\n\n")
                sys.stdout.write(render(rows, selected, spy.decoded(selected) if selected else None) + "\n")
                sys.stdout.flush()
                next_draw = now + args.interval
            fds = [lc.fileno()] + ([sys.stdin] if tty else [])
            ready, _, _ = select.select(fds, [], [], max(0.0, next_draw - time.monotonic()))
            if lc.fileno() in ready:
                lc.handle_timeout(0)
            if tty and sys.stdin in ready:
                key = os.read(sys.stdin.fileno(), 8).decode(errors="ignore")
                names = sorted(spy.channels)
                if "q" in key:
                    return 0
                if names:
                    i = names.index(selected) if selected in names else 0
                    if key in ("\x1b[B", "j", "n"):
                        selected = names[min(i + 1, len(names) - 1)]
                    elif key in ("\x1b[A", "k", "p"):
                        selected = names[max(i - 1, 0)]
                next_draw = 0.0
    except KeyboardInterrupt:
        return 0
    finally:
        if old is not None:
            import termios

            termios.tcsetattr(sys.stdin, termios.TCSADRAIN, old)
