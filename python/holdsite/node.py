"""Any grasp detector in the cell: an external vision node (docs/external.md).

With ``[vision] source = "external"`` (``holdsited --vision external``, ``holdsite run --vision
external``) the controller runs no proposer of its own: a node reads the bin frames the cell
publishes (HOLDSITE_CAMERA_A/B) and answers each on HOLDSITE_EXT_VISION_A/B (``ext_vision_t``)
with the frame's request id and its sites. ``vision_node(fn)`` makes such a node of any function

    fn(image) -> [(x, y, angle_deg, score), ...]

``image`` a (height, width) uint8 array (a copy: the function may write into it); ``x`` the
column and ``y`` the row in pixels, ``angle_deg`` the jaws' closing direction in the image
(degrees from +x towards +y, any value: it is taken modulo 180), ``score`` higher is better. An
empty list says the bin is empty. The node measures the function's wall time on each frame
itself and sends it; the controller charges it on the simulated clock, drops sites outside the
image, masks the rest with its own failure memory and tries the best three by score.

    >>> import holdsite
    >>> node = holdsite.vision_node(my_detector)
    >>> node.run("udpm://239.255.76.67:7667?ttl=0")   # beside holdsited --vision external
    >>> Session(..., config='[vision]\\nsource = "external"', nodes=[node])   # or in one process

A function that raises, or returns something that is not such a list, gets the frame skipped at
once (the answer carries the error) rather than after the budget; the node goes on.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import pathlib
import sys
import time
from collections.abc import Callable

from . import msg

MAX_SITES = 1000  # ext_vision_t's limit (ExternalVision::kMaxSites): more is not an answer
CLOCKS = ("wall", "cpu")


class VisionNode:
    """An external vision node around ``fn`` (see the module's docstring).

    ``handle(channel, data)`` answers one message (a bin frame) with the replies to publish, as
    ``[(channel, bytes)]``: the harness calls it for every message of its bus, ``run(url)`` for
    every message of an LCM bus. ``clock``: "wall" (the default: the function's latency, what the
    cell waits for; a busy machine charges more) or "cpu" (this thread's CPU time: no waiting for
    the CPU, but a function that computes on other threads or a GPU is undercharged).

    Counters: ``frames`` answered, ``failures`` (the function raised or returned garbage),
    ``compute_seconds`` (the total charged) and ``overhead_seconds`` (the node's own time around
    the function: decoding the frame, checking and encoding the answer)."""

    def __init__(self, fn: Callable, *, name: str | None = None, clock: str = "wall"):
        if not callable(fn):
            raise TypeError(f"vision_node: {fn!r} is not callable; expected a function image -> [(x, y, angle_deg, score)]")
        if clock not in CLOCKS:
            raise ValueError(f"vision_node: clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
        self.fn = fn
        self.name = name or f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', repr(fn))}"
        self.clock = clock
        self._timer = time.perf_counter if clock == "wall" else time.thread_time
        self.frames = 0
        self.failures = 0
        self.compute_seconds = 0.0
        self.overhead_seconds = 0.0
        self._answered: dict[int, tuple[int, bytes]] = {}  # bin -> (request id, reply) of its newest frame

    def __repr__(self) -> str:
        return f"VisionNode({self.name!r}, frames={self.frames}, failures={self.failures})"

    def handle(self, channel: str, data: bytes) -> list[tuple[str, bytes]]:
        """The replies to one message: an answer to a bin frame, nothing for anything else. A
        frame seen again (the cell repeats a frame the controller missed) gets the same answer
        again, not a second analysis."""
        if channel not in msg.CAMERA:
            return []
        t0 = time.perf_counter()
        try:
            im = msg.decode_frame(data)
        except Exception:  # noqa: BLE001 - not a frame: the controller says so, not ours to judge
            return []
        if im.kind != msg.image_t.KIND_BIN or im.bin not in (0, 1) or im.request_id <= 0:
            return []
        out = msg.EXT_VISION[im.bin]
        seen = self._answered.get(im.bin)
        if seen is not None and seen[0] == im.request_id:
            return [(out, seen[1])]
        import numpy as np

        reply = msg.ext_vision_t()
        reply.request_id, reply.bin, reply.image_index, reply.node = im.request_id, im.bin, im.image_index, self.name
        try:
            # uint8 gray, or a depth camera's uint16 distance counts as it sends them (0 = no data)
            image = msg.frame_pixels(im)
        except ValueError:
            reply.error = f"frame {im.image_index}: {len(im.data)} bytes do not make {im.width} x {im.height} pixels"
            image = None
        spent = in_fn = 0.0  # the charge (this node's clock), and the wall time inside the function
        if image is not None:
            c0, w0 = self._timer(), time.perf_counter()
            try:
                result = self.fn(image)
                spent, in_fn = self._timer() - c0, time.perf_counter() - w0
                sites = _sites(result)
            except Exception as exc:  # noqa: BLE001 - any failure of the user's function is reported, not fatal
                if not in_fn:
                    spent, in_fn = self._timer() - c0, time.perf_counter() - w0
                reply.error = f"{type(exc).__name__}: {exc}"[:500]
                sites = []
            if not reply.error:
                reply.num_sites = len(sites)
                reply.x_px = [s[0] for s in sites]
                reply.y_px = [s[1] for s in sites]
                reply.angle_rad = [math.radians(s[2]) for s in sites]  # the messages' unit (docs/messages.md)
                reply.score = [s[3] for s in sites]
        reply.compute_seconds = spent
        data_out = reply.encode()
        self._answered[im.bin] = (im.request_id, data_out)
        self.frames += 1
        self.failures += bool(reply.error)
        self.compute_seconds += spent
        self.overhead_seconds += time.perf_counter() - t0 - in_fn
        return [(out, data_out)]

    def run(self, url: str = "udpm://239.255.76.67:7667?ttl=0", *, seconds: float | None = None,
            stop: Callable[[], bool] | None = None, on_ready: Callable[[], None] | None = None) -> int:
        """Serves the frames of the LCM bus at ``url`` until ``stop()`` is true, ``seconds`` of
        wall time have passed, or SIGINT/SIGTERM (KeyboardInterrupt); returns the frames answered.
        ``on_ready()`` is called once it is subscribed: frames published before are not seen."""
        import lcm

        try:
            bus = lcm.LCM(url)
        except (OSError, RuntimeError) as exc:
            raise RuntimeError(f"vision node: cannot open the LCM bus {url!r} ({exc}); on a host with only loopback, "
                               "multicast needs `ip link set lo up && ip route add 224.0.0.0/4 dev lo` (as root)") from None
        replies: list[tuple[str, bytes]] = []
        for ch in msg.CAMERA:
            bus.subscribe(ch, lambda c, d: replies.extend(self.handle(c, d)))
        if on_ready is not None:
            on_ready()
        end = None if seconds is None else time.monotonic() + seconds
        while (stop is None or not stop()) and (end is None or time.monotonic() < end):
            bus.handle_timeout(100)
            for ch, d in replies:
                bus.publish(ch, d)
            replies.clear()
        return self.frames


def vision_node(fn: Callable, *, name: str | None = None, clock: str = "wall") -> VisionNode:
    """An external vision node around ``fn(image) -> [(x, y, angle_deg, score)]`` (VisionNode)."""
    return VisionNode(fn, name=name, clock=clock)


def _sites(result) -> list[tuple[float, float, float, float]]:
    """The function's result as (x, y, angle_deg, score) floats; TypeError/ValueError say what is wrong."""
    if result is None:
        raise TypeError("the function returned None; expected a list of (x, y, angle_deg, score) (an empty list: the bin is empty)")
    try:
        items = list(result)
    except TypeError:
        raise TypeError(f"the function returned {type(result).__name__}, not a list of (x, y, angle_deg, score)") from None
    if len(items) > MAX_SITES:
        raise ValueError(f"the function returned {len(items)} sites; at most {MAX_SITES}")
    out = []
    for i, s in enumerate(items):
        try:
            t = tuple(float(v) for v in s)
        except (TypeError, ValueError):
            raise TypeError(f"site {i} is {s!r}, not four numbers (x, y, angle_deg, score)") from None
        if len(t) != 4:
            raise ValueError(f"site {i} has {len(t)} numbers, not four (x, y, angle_deg, score)")
        out.append(t)
    return out


def load_function(spec: str) -> Callable:
    """``MODULE:FUNCTION`` (a module importable from here or the current folder) or
    ``path/to/file.py:FUNCTION``; ValueError names what cannot be found."""
    module_name, sep, attr = spec.rpartition(":")
    if not sep or not module_name or not attr:
        raise ValueError(f"--node {spec!r}: expected MODULE:FUNCTION or path/to/file.py:FUNCTION")
    if module_name.endswith(".py") or "/" in module_name:
        path = pathlib.Path(module_name)
        if not path.is_file():
            raise ValueError(f"--node {spec!r}: no file {path}")
        mod_spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(mod_spec)
        try:
            mod_spec.loader.exec_module(module)
        except Exception as exc:  # noqa: BLE001 - the user's module failed to load: say so, naming it
            raise ValueError(f"--node {spec!r}: loading {path} failed: {type(exc).__name__}: {exc}") from exc
    else:
        if "" not in sys.path and str(pathlib.Path.cwd()) not in sys.path:
            sys.path.insert(0, str(pathlib.Path.cwd()))  # a module beside the user, as `python -m` finds it
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise ValueError(f"--node {spec!r}: cannot import {module_name} ({exc})") from exc
    fn = module
    for part in attr.split("."):
        fn = getattr(fn, part, None)
        if fn is None:
            raise ValueError(f"--node {spec!r}: {module_name} has no {attr}")
    if not callable(fn):
        raise ValueError(f"--node {spec!r}: {attr} is not a function")
    return fn


def resolve_spec(spec: str) -> str:
    """``spec`` with a file path made absolute, so that another process (a Dask worker, a node
    started elsewhere) finds the same file."""
    module_name, sep, attr = spec.rpartition(":")
    if sep and (module_name.endswith(".py") or "/" in module_name):
        return f"{pathlib.Path(module_name).resolve()}:{attr}"
    return spec


def node_from_spec(spec: str, *, clock: str = "wall", params: dict | None = None) -> VisionNode:
    """The node of ``MODULE:FUNCTION`` (load_function), named by it; ``params``: keyword
    arguments every call of the function gets (named in the node's name too)."""
    fn = load_function(spec)
    if not params:
        return VisionNode(fn, name=spec, clock=clock)
    import functools

    args = ", ".join(f"{k}={v!r}" for k, v in sorted(params.items()))
    return VisionNode(functools.partial(fn, **params), name=f"{spec}({args})", clock=clock)

