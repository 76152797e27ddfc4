"""Many seeded sessions, and every one's result: the one place that runs them.

    >>> from holdsite.sessions import SessionSpec, run_sessions
    >>> specs = [SessionSpec(seed=s, parts={"connecting_rod": 20}) for s in (1000, 1001)]
    >>> results = run_sessions(specs, jobs=2)       # summaries (holdsite.summary), in spec order

Without ``jobs`` the sessions run one after the other in this process; with ``jobs`` N they are
Dask tasks on a LocalCluster of N worker processes started for the call, and with ``scheduler``
Dask tasks on a running cluster (docs/cli.md). The workers are spawned, which re-imports the
calling script: a script that passes ``jobs`` keeps its work under ``if __name__ == "__main__":``.

Every result has a ``verdict`` (holdsite.summary: ``stopped early``, ``finished``, ``emptied``).
A session that raises does not stop the others: its result is its summary up to the error (what
it removed until then), with ``error`` and ``failure`` (the exception, as text) and the verdict
``stopped early``; a session that could not even start is a record of the spec with zero counts.
So a caller sees every session, stopped ones included, and counts each with what it removed;
``stopped``, ``verdict_line`` and ``exit_code`` are the one way the commands report them
(``--allow-stopped``, ``add_stop_option``). With ``out``,
each result is written to ``out/<spec.name>.json`` as soon as its session ends, and a later call
takes a saved result instead of running its session again, if the same build (``build_id``)
made it. ``campaign``, ``compare-filters``, ``train``, ``analyze cycle`` and the bench/ scripts
all run their sessions here, and name their seeds the same way (``add_seed_options``).
"""

from __future__ import annotations

import functools
import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .summary import STOPPED, VERDICTS, verdict

EXIT_STOPPED = 3  # as holdsite run's: a session stopped early (docs/cli.md, exit codes)


@dataclass(frozen=True)
class SessionSpec:
    """One seeded session. ``extract(session)`` (a module-level function, so that it can be sent
    to a worker process) adds its dict to the result, from the finished harness.Session."""

    seed: int
    parts: Mapping[str, int]              # parts per bin, {type: count}
    config: str = ""                      # the controller's TOML text
    cell_params: Mapping = field(default_factory=dict)
    one_bin: bool = False                 # load bin A only (one load); default both bins (two loads)
    cycles: int | None = None             # stop after this many image cycles; None: until the bins are empty
    keep_images: int = 4                  # bin frames the session keeps per bin (harness.Session)
    extract: Callable | None = None
    label: Mapping = field(default_factory=dict)  # keys copied into the result (part, method, ...)
    name: str | None = None               # file name under ``out`` without .json (e.g. rod/pj/seed_1000)
    # An external vision node, MODULE:FUNCTION (holdsite.node), on the session's own bus, for a
    # config with [vision] source = "external"; a name, not a function, so that it goes to a worker.
    node: str | None = None
    node_clock: str = "wall"              # what the node charges: "wall" or "cpu" (holdsite.node.VisionNode)
    node_params: Mapping = field(default_factory=dict)  # keyword arguments the node's function is called with


@functools.cache
def build_id() -> str:
    """Fingerprint of the compiled core (vision, controller, sim): a session recorded by another
    build is not taken for this one's when a run resumes."""
    import hashlib

    from . import _core

    h = hashlib.sha256()
    with open(_core.__file__, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:16]


def run_session(spec: SessionSpec, out: str | None = None, build: str | None = None) -> dict:
    """One session to its end (or to ``spec.cycles``); its summary, label and extract. Saved
    atomically to ``out/<spec.name>.json`` when both are given."""
    from .harness import Session, prepare_cell

    t0 = time.perf_counter()
    parts = dict(spec.parts)
    # Calibrated on the empty cell, before the parts drop (or from the configured file).
    cell, calibration, _ = prepare_cell(spec.seed, parts, config=spec.config, cell_params=spec.cell_params, one_bin=spec.one_bin)
    nodes = []
    if spec.node:
        from .node import node_from_spec

        nodes = [node_from_spec(spec.node, clock=spec.node_clock, params=spec.node_params)]
    s = Session(seed=spec.seed, parts=parts, config=spec.config, cell=cell, keep_images=spec.keep_images, calibration=calibration,
                nodes=nodes)
    error = None
    try:
        if spec.cycles is None:
            s.run()
        else:
            n = 0
            while n < spec.cycles and s.run_cycle():
                n += 1
    except Exception as exc:  # noqa: BLE001 - the session stopped early: keep what it did until then
        error = f"{type(exc).__name__}: {exc}"
    summary = s.summary()
    if nodes:
        # What the node measured around its function, frame by frame (the controller charged the same).
        n = nodes[0]
        summary["external"] = {"node": n.name, "clock": n.clock, "frames": n.frames, "failures": n.failures,
                               "compute_seconds": n.compute_seconds, "overhead_seconds": n.overhead_seconds}
    if spec.one_bin:
        summary["parts_loaded"] = sum(parts.values())  # the summary counts two bins
    if error is not None:
        summary.update(error=error, failure=summary["failure"] or error, finished=False, verdict=STOPPED)
        summary["verdict_reason"] = summary["failure"]
    if spec.extract is not None:
        try:
            summary.update(spec.extract(s))
        except Exception as exc:  # noqa: BLE001 - e.g. a figure of a session that stopped before any image
            if error is None:
                raise
            summary["extract_error"] = f"{type(exc).__name__}: {exc}"
    summary["wall_seconds"] = time.perf_counter() - t0
    summary.update(spec.label)
    summary["build"] = build or build_id()
    if out is not None and spec.name is not None:
        _save(Path(out) / f"{spec.name}.json", summary)
    return summary


def _save(path: Path, record: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=2))
    os.replace(tmp, path)  # a reader never sees half a file, even if this process is killed


def _failed(spec: SessionSpec, exc: BaseException) -> dict:
    """The record of a session that never ran (its cell or controller could not be made): the
    summary of no statistics and no census (it removed nothing; what is in the bins is unknown)."""
    from . import msg
    from .summary import summarize

    why = f"{type(exc).__name__}: {exc}"
    r = summarize(msg.cycle_stats_t(), None, seed=spec.seed, parts=spec.parts, mode="in-process")
    r["parts_loaded"] = sum(spec.parts.values()) * (1 if spec.one_bin else 2)
    r.update(spec.label)
    r.update(finished=False, failure=why, error=why, verdict=STOPPED, verdict_reason=why)
    return r


class _InProcess:
    """Runs each session in this process, one after the other (``jobs`` None: no pickling, results
    may hold anything, e.g. the session's images)."""

    def map(self, fn, items):
        for it in items:
            try:
                yield it, fn(it), None
            except Exception as exc:  # noqa: BLE001 - kept in the result, reported by the caller
                yield it, None, exc


# A session holds the GIL nearly all the time; every wake-up of a worker's other threads (the
# statistical profiler every 10 ms, the event loop's health tick every 20 ms, the system and
# memory monitors) takes it away, and on a loaded machine the hand-over costs a scheduler time
# slice each time. The LocalCluster's workers wake rarely; docs/cli.md gives the same settings
# as environment variables for `dask worker`.
QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.worker.memory.monitor-interval": "5s",
}

# How long a command waits for a first worker of a cluster it did not start. The wait to connect
# is Dask's own distributed.comm.timeouts.connect (30 s unless set, e.g. by
# DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=5s).
WORKER_WAIT_S = 120.0


def connect_wait() -> str:
    """Dask's distributed.comm.timeouts.connect, checked: ValueError names a setting that is no
    positive duration (Dask itself would fail with a KeyError deep in the connection)."""
    import math

    import dask
    from dask.utils import parse_timedelta

    raw = dask.config.get("distributed.comm.timeouts.connect")
    try:
        seconds = parse_timedelta(raw, default="seconds")
    except (KeyError, ValueError, TypeError):
        seconds = None
    if seconds is None or not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"distributed.comm.timeouts.connect (DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT) = {raw!r}: "
                         "expected a positive duration such as 5s")
    return raw


class _Dask:
    """Runs sessions as Dask tasks, yielding each as it ends: on a LocalCluster of ``jobs`` worker
    processes (one thread each: the sim and the controller are single-threaded, and two ODE worlds
    must not step at once in one process) that lives as long as ``map``, or on the cluster whose
    scheduler is at ``scheduler``. A session whose worker dies is run again on another worker by
    the scheduler (up to distributed.scheduler.allowed-failures times)."""

    def __init__(self, jobs: int | None, scheduler: str | None):
        self.jobs, self.scheduler = jobs, scheduler

    def _client(self):
        import contextlib
        import logging

        import dask
        from distributed import Client, LocalCluster

        wait = connect_wait()  # a LocalCluster's client waits by it too
        if self.scheduler is None:
            stack = contextlib.ExitStack()
            # Free ports for the scheduler and its HTTP server (which it starts even without a
            # dashboard, on 8787 unless told), so that commands never clash; no memory limit, so
            # that a shared, loaded machine never pauses or kills a worker mid-session on a guess
            # of its share; warnings and info logs silenced (stderr is the progress lines').
            stack.enter_context(dask.config.set(QUIET_WORKERS))
            cluster = stack.enter_context(LocalCluster(
                n_workers=self.jobs, threads_per_worker=1, processes=True, host="127.0.0.1", scheduler_port=0,
                dashboard_address="127.0.0.1:0", memory_limit=0, silence_logs=logging.ERROR))
            client = stack.enter_context(Client(cluster))
            return stack, client
        try:
            client = Client(self.scheduler, timeout=wait)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConnectionError(f"--scheduler {self.scheduler}: cannot reach a Dask scheduler there in {wait} ({exc}); "
                                  f"start one with `dask scheduler --port PORT` (docs/cli.md)") from None
        stack = contextlib.ExitStack()
        stack.enter_context(client)
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except TimeoutError:
            stack.close()
            raise TimeoutError(f"--scheduler {self.scheduler}: no worker joined in {WORKER_WAIT_S:.0f} s; start "
                               f"one with `dask worker {self.scheduler} --nthreads 1` (docs/cli.md)") from None
        return stack, client

    def map(self, fn, items):
        from distributed import as_completed

        items = list(items)
        if not items:
            return
        stack, client = self._client()
        with stack:
            # pure=False: two identical specs (the same seed twice) are two sessions, never one
            # task's result shared.
            futs = {client.submit(fn, it, pure=False): it for it in items}
            for f in as_completed(futs):
                it = futs.pop(f)
                if f.status == "error":
                    yield it, None, f.exception()
                else:
                    yield it, f.result(), None
                f.release()  # a result the scheduler need not keep once it is here


def executor(jobs: int | None, scheduler: str | None = None):
    """The one seam where sessions meet the machinery that runs them: ``map(fn, items)`` yields
    (item, result, exception) as each ends, in any order. ``jobs`` None and no ``scheduler``: in
    this process; else Dask tasks (a LocalCluster of ``jobs`` workers, or the cluster at
    ``scheduler``)."""
    if jobs is not None and jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    if jobs is None and scheduler is None:
        return _InProcess()
    return _Dask(jobs, scheduler)


class _Call:
    """run_session with a fixed build, picklable for the workers. The result is saved by the
    caller as it arrives (a worker of a remote cluster does not share the caller's disk)."""

    def __init__(self, build):
        self.build = build

    def __call__(self, item):
        here = build_id()
        if here != self.build:
            # A worker with another holdsite would label its sessions as this build's.
            raise RuntimeError(f"this worker's holdsite build is {here}, the command's {self.build}: install the "
                               f"same holdsite on every worker")
        return run_session(item[1], None, self.build)


def run_sessions(specs: Sequence[SessionSpec], *, jobs: int | None = None, scheduler: str | None = None,
                 out: str | os.PathLike | None = None,
                 progress: Callable[[SessionSpec, dict], None] | None = None,
                 on_stale: Callable[[int], None] | None = None) -> list[dict]:
    """Every spec's result, in the order of ``specs``: its summary (saved ones taken from ``out``
    when the same build made them), or the record of why it stopped (``error``). ``jobs`` None
    and no ``scheduler``: one after the other in this process; ``jobs`` N: Dask tasks on a
    LocalCluster of N worker processes started here; ``scheduler`` (tcp://HOST:PORT): Dask tasks
    on that cluster. ``progress(spec, result)`` after each session run here; ``on_stale(n)``
    before running, when n saved results came from another build."""
    build = build_id()
    results: list[dict | None] = [None] * len(specs)
    todo, stale = [], 0
    for i, spec in enumerate(specs):
        path = Path(out) / f"{spec.name}.json" if out is not None and spec.name is not None else None
        if path is not None and path.exists():
            saved = json.loads(path.read_text())
            if isinstance(saved, dict) and saved.get("build") == build:
                saved.setdefault("verdict", verdict(saved))  # saved before verdicts were recorded
                results[i] = saved
                continue
            stale += 1
        todo.append(i)
    if stale and on_stale is not None:
        on_stale(stale)
    call = _Call(build)
    for (i, spec), result, exc in executor(jobs, scheduler).map(call, [(i, specs[i]) for i in todo]):
        if exc is None:
            if out is not None and spec.name is not None:
                _save(Path(out) / f"{spec.name}.json", result)  # as it arrives: an interrupted run resumes
        else:
            result = _failed(spec, exc)
        results[i] = result
        if progress is not None:
            progress(spec, result)
    return results  # type: ignore[return-value]


# --- reporting the verdicts, the same way in every command ------------------------------------

def _who(r: Mapping) -> str:
    label = ", ".join(str(r[k]) for k in ("part", "method", "arm", "label") if k in r)
    return f"seed {r['seed']}" + (f" ({label})" if label else "")


def stopped(results: Sequence[Mapping]) -> list[Mapping]:
    """The sessions that stopped early."""
    return [r for r in results if r.get("verdict", verdict(r)) == STOPPED]


def verdict_counts(results: Sequence[Mapping]) -> dict[str, int]:
    """{verdict: sessions}, every verdict present (zeros included)."""
    counts = {v: 0 for v in VERDICTS}
    for r in results:
        v = r.get("verdict", verdict(r))
        counts[v] = counts.get(v, 0) + 1
    return counts


def stopped_text(results: Sequence[Mapping], *, markdown: bool = False) -> str:
    """The stopped sessions and why, for a table's "stopped early" column ("" if none):
    'seed 1003 (17 removed): the robot is stuck ...'."""
    items = [f"seed {r['seed']} ({r.get('parts_removed', 0)} removed): {r.get('failure') or r.get('error')}"
             for r in stopped(results)]
    text = "; ".join(items)
    return text.replace("|", "\\|") if markdown else text


def verdict_text(r: Mapping) -> str:
    """A session's verdict, what it removed, and why it is not emptied."""
    v = r.get("verdict", verdict(r))
    why = r.get("verdict_reason") or (r.get("failure") or r.get("error") if v == STOPPED else "")
    return f"{v}, {r.get('parts_removed', 0)} removed, {r.get('parts_left')} left" + (f": {why}" if why else "")


def verdict_line(r: Mapping) -> str:
    """One line per session: who, then verdict_text."""
    return f"{_who(r)}: {verdict_text(r)}"


def add_stop_option(p) -> None:
    """``--allow-stopped``: exit 0 even when a session stopped early (its figures still count)."""
    p.add_argument("--allow-stopped", action="store_true",
                   help=f"exit 0 even if a session stopped early (default: exit {EXIT_STOPPED}); "
                        "stopped sessions count with what they removed either way")


def exit_code(results: Sequence[Mapping], allow_stopped: bool = False, *, command: str = "holdsite", stream=None) -> int:
    """0, or EXIT_STOPPED when a session stopped early and ``allow_stopped`` is not set; says
    which on ``stream`` (default stderr)."""
    import sys

    bad = stopped(results)
    if not bad:
        return 0
    stream = stream or sys.stderr
    n = len(results)
    print(f"{command}: {len(bad)} of {n} session(s) stopped early"
          + (" (--allow-stopped: exit 0)" if allow_stopped else f" (exit {EXIT_STOPPED}; --allow-stopped to exit 0)"),
          file=stream)
    for r in bad:
        print(f"  {verdict_line(r)}", file=stream)
    return 0 if allow_stopped else EXIT_STOPPED


def raise_first_error(results: Sequence[dict]) -> None:
    """RuntimeError naming the first session that raised, if one did."""
    for r in results:
        if r.get("error"):
            label = ", ".join(f"{k} {v}" for k, v in r.items() if k in ("part", "method", "arm"))
            raise RuntimeError(f"session seed {r['seed']}{' (' + label + ')' if label else ''}: {r['error']}")


# --- naming the seeds, the same way in every command -------------------------------------------

def add_seed_options(p, *, seed: int, loads: int, per_session: int = 2) -> None:
    """``--seed S --loads N`` (N bin loads from seed S on, ``per_session`` loads per session) or
    ``--seeds S,S,...`` (the sessions' seeds, explicitly)."""
    per = "two per session, seeds S, S+1, ..." if per_session == 2 else "one per session, seeds S, S+1, ..."
    p.add_argument("--seed", type=int, default=seed, help=f"seed of the first session (default {seed})")
    p.add_argument("--loads", type=int, default=loads, help=f"bin loads ({per}; default {loads})")
    p.add_argument("--seeds", default=None, metavar="S,S,...",
                   help="the sessions' seeds, comma-separated, instead of --seed and --loads")
    p.set_defaults(loads_per_session=per_session)


def seeds_from(args) -> list[int]:
    """The session seeds that add_seed_options' options name; ValueError names a bad option."""
    per = getattr(args, "loads_per_session", 2)
    if args.seeds is not None:
        try:
            seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
        except ValueError:
            raise ValueError(f"--seeds {args.seeds!r}: expected integers separated by commas") from None
        if not seeds:
            raise ValueError("--seeds: at least one seed")
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"--seeds {args.seeds!r}: a seed is named twice")
        return seeds
    if per == 2 and (args.loads < 2 or args.loads % 2):
        raise ValueError(f"--loads must be an even number >= 2 (two bins per session), got {args.loads}")
    if args.loads < 1:
        raise ValueError(f"--loads must be >= 1, got {args.loads}")
    return [args.seed + k for k in range(args.loads // per)]


# --- where the sessions run, the same way in every command ---------------------------------------

def add_cluster_options(p, *, jobs: int | None = None) -> None:
    """``--jobs N`` (a LocalCluster of N worker processes that the command starts and stops;
    default ``jobs``, else the cores) or ``--scheduler tcp://HOST:PORT`` (a running Dask cluster)."""
    cores = os.cpu_count() or 1
    default = jobs or cores
    p.add_argument("--jobs", type=int, default=default,
                   help=f"worker processes of the Dask LocalCluster this command starts (default {default}"
                        f"{', the cores' if jobs is None else ''})")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run the sessions on the Dask cluster of this scheduler instead (started with "
                        "`dask scheduler` and `dask worker ... --nthreads 1`, holdsite installed on every worker)")


def cluster_from(args) -> dict:
    """run_sessions' ``jobs`` and ``scheduler`` from add_cluster_options' options; ValueError names a bad one."""
    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    sched = args.scheduler
    if sched is not None:
        if "://" not in sched:
            sched = "tcp://" + sched
        host, _, port = sched.partition("://")[2].rpartition(":")
        if not host or not port.isdigit():
            raise ValueError(f"--scheduler {args.scheduler!r}: expected tcp://HOST:PORT")
    return {"jobs": args.jobs, "scheduler": sched}
