"""Soak: many loads back to back through one holdsited and one holdsite-sim over UDP (not in CI).

    .venv/bin/python bench/bench_soak.py                       # 50 loads of 5 rods per bin
    .venv/bin/python bench/bench_soak.py --loads 20 --no-docs  # shorter, print only

The sim is started with --reload --same-pile and the controller with --loads N: when both bins
are empty the controller sends the arm HOME and a RELOAD, the sim drops the first load's piles
into both bins again, and the session goes on in the same two processes (--varied-piles drops a
new pile each time, as a cell would). The loads are not the same work as each other (the picking
goes its own way from the second load on), but the whole soak is deterministic: a second run does
the same loads, to the simulated microsecond. At the end of every load (holdsited's "load K done"
line) this reads both processes' resident memory (VmRSS), open file descriptors (/proc/PID/fd)
and CPU time (/proc/PID/stat), and the sim logs its physics' work (contact joints made, parts
awake). Flat means: RSS slope under 1 MB per 10 loads after load 5, the same open descriptors at
load 5 and at the last but one (the last races the exit), and CPU per image cycle within ±2 % from
the first ten loads to the last ten (loads 2-11: load 1 also carries the start-up and the
calibration); and the sim's census at its exit accounts for every part loaded.

The host's speed moves more than that on these shared machines: the same 50 loads read the sim's
CPU per cycle from -8 % to +14 % between the windows in four runs. Two measures take it out:
- one run: each load's CPU divided by a reference timed right after it (a fresh cell, seed 11,
  settling 20 rods and rendering ten frames, about 0.3 s on this thread's CPU clock); it samples
  the host for a tenth of the load's time, so it takes out slow drifts only;
- --repeat R: the soak R times, each load's CPU its least over the runs (the runs are checked to
  do the same loads): interference only ever adds CPU time, so the least is the load's own cost.
    .venv/bin/python bench/bench_soak.py --repeat 4   # about 15 minutes
Rewrites the block between the markers in docs/faults.md.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time

from holdsite import faults
from holdsite.executables import exe, supervised_env

DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs" / "faults.md"
BEGIN, END = "<!-- bench_soak: begin -->", "<!-- bench_soak: end -->"
LOAD = re.compile(r"load (\d+) done: (\d+) parts removed in (\d+) image cycles, (\d+) attempts; session t = ([\d.]+) s")
TICKS = os.sysconf("SC_CLK_TCK")


def proc_sample(pid: int) -> dict | None:
    """RSS, descriptors and CPU of a running process; None once it has exited (a zombie has no
    VmRSS): the sim ends with the session, sometimes before the last load's line is read."""
    try:
        status = pathlib.Path(f"/proc/{pid}/status").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    rss = re.search(r"VmRSS:\s+(\d+) kB", status)
    if rss is None:
        return None
    rss_kb = int(rss.group(1))
    fds = len(os.listdir(f"/proc/{pid}/fd"))
    stat = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = (int(stat[11]) + int(stat[12])) / TICKS  # utime + stime, in clock ticks (10 ms)
    # The scheduler's running time of each thread, in ns: a load of holdsited costs a few tens of
    # ms, which clock ticks would measure to no better than a few per cent. A thread that has
    # exited is no longer listed (both daemons run one thread; the tick count says if that changes).
    ns = 0
    for task in os.listdir(f"/proc/{pid}/task"):
        try:
            ns += int(pathlib.Path(f"/proc/{pid}/task/{task}/schedstat").read_text().split()[0])
        except (FileNotFoundError, ProcessLookupError):
            pass
    cpu = ns / 1e9 if ns / 1e9 >= ticks - 0.02 else ticks  # short: an exited thread took its share along
    return {"rss_mb": rss_kb / 1024, "fds": fds, "cpu_s": cpu}


def reference_cpu() -> float:
    """CPU seconds (this thread's clock) of a fixed piece of the sim's work: always the same
    computation, so its time follows the host's speed alone."""
    from holdsite.sim import Cell

    c0 = time.thread_time()
    cell = Cell(seed=11)
    rep = cell.load("A", {"connecting_rod": 20})
    for _ in range(10):
        cell.render("A")
    assert rep["settled"], rep
    return time.thread_time() - c0


def slope(xs, ys) -> float:
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)


def drift(rows, num: str, den: str, per_reference: bool = False) -> tuple[float, float] | None:
    """The least-squares trend of num/den (divided by the load's reference CPU when asked) over the
    loads (load 1 left out), in % of the mean per 10 loads, with its 95 % half-width: on a shared
    machine one load's CPU time scatters by tens of per cent, so two windows' means alone cannot
    tell a drift of 2 % from the scatter."""
    rs = [r for r in rows if r["load"] >= 2 and r[den] > 0]
    if len(rs) < 4:
        return None
    xs, ys = [r["load"] for r in rs], [r[num] / r[den] / (r["ref_cpu_s"] if per_reference else 1.0) for r in rs]
    n, b = len(xs), slope(xs, ys)
    mx, my = sum(xs) / n, sum(ys) / n
    resid = sum((y - my - b * (x - mx)) ** 2 for x, y in zip(xs, ys)) / (n - 2)
    se = (resid / sum((x - mx) ** 2 for x in xs)) ** 0.5
    return 1000 * b / my, 1000 * 1.96 * se / my


WORK = re.compile(r"reload (\d+): since the last, (\d+) physics steps, (\d+) contact joints, (\d+) awake part-steps")
TOTAL = re.compile(r"physics work: (\d+) contact joints, (\d+) awake part-steps in (\d+) steps")


def attach_work(rows: list[dict], sim_log: str) -> None:
    """Each load's physics work from the sim's log. Its line at RELOAD k covers load k's picking and the
    drop of load k + 1 (the RELOAD drops it); a load's CPU sample covers its own drop and picking. With the
    same piles the drops are the same work, so the two line up; the last load's is the total's remainder."""
    lines = {int(m[1]): (int(m[2]), int(m[3]), int(m[4])) for m in WORK.finditer(sim_log)}
    total = TOTAL.search(sim_log)
    if total:
        tot = (int(total[3]), int(total[1]), int(total[2]))
        last = len(lines) + 1
        lines[last] = tuple(t - sum(v[i] for v in lines.values()) for i, t in enumerate(tot))
    for r in rows:
        if r["load"] in lines:
            r["steps"], r["contact_joints"], r["awake_part_steps"] = lines[r["load"]]


def run_once(a) -> dict:
    """One soak: both daemons over UDP, a sample of each at every load's end."""
    url = faults.udp_url(7)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cfg = pathlib.Path(tmp) / "soak.toml"
        # The simulated-time cap is for the session, and this session is all the loads.
        cfg.write_text(f"[session]\nmax_sim_seconds = {600.0 * a.loads}\n")
        sim_err = open(pathlib.Path(tmp) / "sim.err", "w")
        # Not --quiet: the sim then logs its physics' work at every RELOAD (the loads' work, below).
        sim = subprocess.Popen([exe("holdsite-sim"), "--lcm-url", url, "--seed", str(a.seed), "--parts", a.parts, "--reload"]
                               + ([] if a.varied_piles else ["--same-pile"]),
                               stderr=sim_err, env=supervised_env())
        ctl = subprocess.Popen([exe("holdsited"), "--lcm-url", url, "--config", str(cfg), "--loads", str(a.loads), "--quiet"],
                               stderr=subprocess.PIPE, text=True, env=supervised_env())
        lines: list[str] = []
        t0 = time.monotonic()

        def read():
            last = (t0, 0.0, None, None)  # wall, session t, holdsited sample, sim sample
            for line in ctl.stderr:
                lines.append(line)
                m = LOAD.search(line)
                if not m:
                    continue
                now = time.monotonic()
                c, s = proc_sample(ctl.pid), proc_sample(sim.pid)
                k, removed, cycles, attempts, t = int(m[1]), int(m[2]), int(m[3]), int(m[4]), float(m[5])
                if c is None or s is None:
                    # A process had exited (the last load): the load counts, its samples cannot be had.
                    unsampled.append({"load": k, "removed": removed, "cycles": cycles})
                    continue
                rows.append({"load": k, "removed": removed, "cycles": cycles, "attempts": attempts,
                             "wall_s": now - last[0], "sim_s": t - last[1],
                             "ctl_cpu_s": c["cpu_s"] - (last[2]["cpu_s"] if last[2] else 0.0),
                             "sim_cpu_s": s["cpu_s"] - (last[3]["cpu_s"] if last[3] else 0.0),
                             "load_avg_1min": os.getloadavg()[0],
                             "ctl_rss_mb": c["rss_mb"], "ctl_fds": c["fds"], "sim_rss_mb": s["rss_mb"], "sim_fds": s["fds"]})
                # After the samples: the reference's own CPU is in neither process's clock.
                rows[-1]["ref_cpu_s"] = reference_cpu()
                print(f"load {k:3d}: {removed:2d} removed, {cycles:2d} cycles, {now - last[0]:5.1f} s wall, "
                      f"holdsited {c['rss_mb']:.1f} MB {c['fds']} fds, holdsite-sim {s['rss_mb']:.1f} MB {s['fds']} fds", file=sys.stderr)
                last = (now, t, c, s)

        unsampled: list[dict] = []
        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        try:
            if a.minutes is not None:
                try:
                    ctl.wait(timeout=60 * a.minutes)
                except subprocess.TimeoutExpired:
                    ctl.send_signal(signal.SIGINT)
            ctl.wait(timeout=120 * a.loads)
            sim.wait(timeout=30)
        finally:
            for p in (ctl, sim):
                if p.poll() is None:
                    p.kill()
                    p.wait()
            reader.join(timeout=5)
            sim_err.close()
        wall = time.monotonic() - t0
        sim_log = (pathlib.Path(tmp) / "sim.err").read_text()
    attach_work(rows, sim_log)
    return {"rows": rows, "unsampled": unsampled, "wall": wall, "ctl_rc": ctl.returncode, "sim_rc": sim.returncode,
            "sim_log": sim_log}


def combine(runs: list[dict]) -> tuple[list[dict], list[dict], dict | None]:
    """One row per load. The soak is deterministic by design (the same piles, the lockstep clock), so R runs
    do the same loads; each load's CPU is then its least over the runs that did that load as the first run
    did it (the same parts removed, cycles, attempts and simulated time): another tenant's cache and memory
    traffic only ever add to a process's CPU time, so the least is the load's own cost with the least
    interference. A run that went another way (on a loaded host a daemon's wall-clock timeout can fire) is
    left out from the load where it parted, and the count of runs behind each load is reported."""
    if len(runs) == 1:
        return runs[0]["rows"], runs[0]["unsampled"], None
    key = lambda r: (r["load"], r["removed"], r["cycles"], r["attempts"], round(r["sim_s"], 6))  # noqa: E731
    base = runs[0]["rows"]
    parted = []  # per later run: the first load where it did not do what run 1 did
    for run in runs[1:]:
        mine = {r["load"]: r for r in run["rows"]}
        first_diff = next((r["load"] for r in base if r["load"] not in mine or key(mine[r["load"]]) != key(r)), None)
        parted.append(first_diff)
    rows, spread, behind = [], [], []
    for r in base:
        each = [r] + [next(x for x in run["rows"] if x["load"] == r["load"]) for run, at in zip(runs[1:], parted)
                      if at is None or r["load"] < at]
        out = dict(r)
        for c in ("sim_cpu_s", "ctl_cpu_s", "ref_cpu_s"):
            out[c] = min(e[c] for e in each)
        for c in ("sim_rss_mb", "ctl_rss_mb", "sim_fds", "ctl_fds"):
            out[c] = max(e[c] for e in each)
        out["load_avg_runs"] = [e["load_avg_1min"] for e in each]
        out["runs_behind"] = len(each)
        behind.append(len(each))
        spread.append(max(e["sim_cpu_s"] for e in each) / out["sim_cpu_s"])
        rows.append(out)
    spread.sort()
    return rows, runs[0]["unsampled"], {"runs": len(runs), "parted_at": parted, "runs_behind_min": min(behind),
                                        "sim_cpu_max_over_min_median": spread[len(spread) // 2],
                                        "sim_cpu_max_over_min_largest": spread[-1]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--loads", type=int, default=50)
    ap.add_argument("--parts", default="connecting_rod:5", help="parts per bin and load; default connecting_rod:5")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--varied-piles", action="store_true",
                    help="a new pile in every load (the seed's sequence) instead of the first load's piles again")
    ap.add_argument("--no-docs", action="store_true", help="do not rewrite docs/faults.md")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeat", type=int, default=1,
                    help="run the soak this many times and take each load's least CPU over the runs (the loads "
                         "repeat exactly; another tenant's work only adds to a process's CPU time)")
    ap.add_argument("--minutes", type=float, default=None,
                    help="stop holdsited (SIGINT: it stops the arm, the sim ends with it) after this much wall time and "
                         "report on the loads done")
    a = ap.parse_args(argv)
    if a.repeat < 1 or a.repeat > 20:
        ap.error(f"--repeat must be 1-20, got {a.repeat}")
    if a.repeat > 1 and (a.varied_piles or a.minutes is not None):
        ap.error("--repeat: only with the same piles and without --minutes (the runs must do the same loads)")
    if a.loads < 12:
        ap.error("--loads must be at least 12 (the first and the last ten loads are compared)")
    per_load = 2 * sum(int(x.split(":")[1]) for x in a.parts.split(","))
    runs = []
    for k in range(a.repeat):
        runs.append(run_once(a))
        if a.repeat > 1:
            print(f"run {k + 1} of {a.repeat} done", file=sys.stderr)
    rows, unsampled, spread = combine(runs)
    wall = sum(r["wall"] for r in runs)
    sim_log = runs[0]["sim_log"]
    ctl_rc = max(r["ctl_rc"] for r in runs)
    sim_rc = max(r["sim_rc"] for r in runs)
    census = re.search(r"parts: bin A (\d+), bin B (\d+), hand (\d+), sites (\d+), out (\d+)", sim_log)
    world = re.search(r"(\d+) parts in the physics world at the end", sim_log)
    a_, b_, hand, sites, out = map(int, census.groups()) if census else (None,) * 5
    # A run stopped early (--minutes) had loaded the bins once more than it emptied.
    done = len(rows) + len(unsampled)
    loaded = per_load * (done if done == a.loads else done + 1)
    accounted = (a_ + b_ + hand + sites + out) if census else None
    # The session's last load ends with both daemons exiting: its sample races their shutdown
    # (descriptors closing, memory freed), so memory and descriptors are read up to the load before.
    held = [r for r in rows if r["load"] < a.loads] or rows
    after5 = [r for r in held if r["load"] >= 5]

    def per_cycle(rs, key):
        return sum(r[key] for r in rs) / max(1, sum(r["cycles"] for r in rs))

    # Load 1 also carries the start-up and the calibration, which are not per-cycle work.
    first, last = [r for r in rows if r["load"] >= 2][:10], rows[-10:]
    res = {
        "loads": done, "parts_per_load": per_load, "wall_s": round(wall, 1), "ctl_exit": ctl_rc, "sim_exit": sim_rc,
        "parts_loaded": loaded, "parts_accounted": accounted, "parts_left": (a_ + b_) if census else None, "parts_in_hand": hand,
        "parts_delivered": sites, "parts_fallen": out, "parts_removed": sum(r["removed"] for r in rows + unsampled),
        "loads_unsampled": [r["load"] for r in unsampled],
        "parts_in_world_at_end": int(world[1]) if world else None,
        "ctl_rss_slope_mb_per_10": 10 * slope([r["load"] for r in after5], [r["ctl_rss_mb"] for r in after5]) if len(after5) > 2 else None,
        "sim_rss_slope_mb_per_10": 10 * slope([r["load"] for r in after5], [r["sim_rss_mb"] for r in after5]) if len(after5) > 2 else None,
        "ctl_fds_5_last": (rows[4]["ctl_fds"], held[-1]["ctl_fds"]) if done >= 5 else None,
        "sim_fds_5_last": (rows[4]["sim_fds"], held[-1]["sim_fds"]) if done >= 5 else None,
        "ctl_rss_5_last": (round(rows[4]["ctl_rss_mb"], 1), round(held[-1]["ctl_rss_mb"], 1)) if done >= 5 else None,
        "sim_rss_5_last": (round(rows[4]["sim_rss_mb"], 1), round(held[-1]["sim_rss_mb"], 1)) if done >= 5 else None,
    }
    for key, name in (("wall_s", "wall"), ("sim_s", "sim"), ("ctl_cpu_s", "ctl_cpu"), ("sim_cpu_s", "sim_cpu")):
        f, l_ = per_cycle(first, key), per_cycle(last, key)
        res[f"{name}_per_cycle_first10"], res[f"{name}_per_cycle_last10"] = f, l_
        res[f"{name}_per_cycle_change_pct"] = 100 * (l_ - f) / f if f else None
    # Per simulated second too: with varied piles the simulated time a cycle takes differs too.
    for key, name in (("sim_cpu_s", "sim_cpu_per_sim_s"),):
        f, l_ = (sum(r[key] for r in rs) / max(1e-9, sum(r["sim_s"] for r in rs)) for rs in (first, last))
        res[f"{name}_first10"], res[f"{name}_last10"] = f, l_
        res[f"{name}_change_pct"] = 100 * (l_ - f) / f if f else None
    for num, den, name in (("sim_cpu_s", "cycles", "sim_cpu_per_cycle"), ("ctl_cpu_s", "cycles", "ctl_cpu_per_cycle"),
                           ("sim_cpu_s", "sim_s", "sim_cpu_per_sim_s")):
        res[f"{name}_drift_pct_per_10"] = drift(rows, num, den)
        res[f"{name}_per_ref_drift_pct_per_10"] = drift(rows, num, den, per_reference=True)
    # The same windows, each load's CPU in units of its reference's: the host's speed divided out.
    for key, name in (("ctl_cpu_s", "ctl_cpu_per_cycle"), ("sim_cpu_s", "sim_cpu_per_cycle")):
        f, l_ = (sum(r[key] / r["ref_cpu_s"] for r in rs) / max(1, sum(r["cycles"] for r in rs)) for rs in (first, last))
        res[f"{name}_per_ref_first10"], res[f"{name}_per_ref_last10"] = f, l_
        res[f"{name}_per_ref_change_pct"] = 100 * (l_ - f) / f if f else None
    # The loads' work: with the same piles every load drops the same parts, but the picking goes its own way
    # from the second load on (the robot starts from HOME, not from the calibration), so the two windows do
    # not do the same physics. The sim's CPU per contact joint made (ODE's solver works on their rows) sets
    # its cost beside its work.
    if all("contact_joints" in r for r in first + last):
        for key in ("contact_joints", "awake_part_steps"):
            f, l_ = (sum(r[key] for r in rs) / max(1, sum(r["cycles"] for r in rs)) for rs in (first, last))
            res[f"{key}_per_cycle_first10"], res[f"{key}_per_cycle_last10"] = f, l_
            res[f"{key}_per_cycle_change_pct"] = 100 * (l_ - f) / f if f else None
        f, l_ = (sum(r["sim_cpu_s"] / r["ref_cpu_s"] for r in rs) / max(1, sum(r["contact_joints"] for r in rs)) for rs in (first, last))
        res["sim_cpu_per_contact_per_ref_first10"], res["sim_cpu_per_contact_per_ref_last10"] = f, l_
        res["sim_cpu_per_contact_per_ref_change_pct"] = 100 * (l_ - f) / f if f else None
    f, l_ = (sum(r["ref_cpu_s"] for r in rs) / len(rs) for rs in (first, last))
    res["ref_cpu_first10"], res["ref_cpu_last10"], res["ref_cpu_change_pct"] = f, l_, 100 * (l_ - f) / f
    # One run: CPU per cycle in units of the reference's. Several: each load's least CPU over the runs.
    verdict_key = "{}_per_ref_change_pct" if spread is None else "{}_change_pct"
    res["repeat"] = spread
    res["flat_cpu_per_cycle"] = all(abs(res[verdict_key.format(n)]) <= 2.0 for n in ("ctl_cpu_per_cycle", "sim_cpu_per_cycle"))
    res["flat_memory"] = all(res[k] is not None and res[k] < 1.0 for k in ("ctl_rss_slope_mb_per_10", "sim_rss_slope_mb_per_10"))
    res["flat_fds"] = res["ctl_fds_5_last"] is not None and res["ctl_fds_5_last"][0] == res["ctl_fds_5_last"][1] \
        and res["sim_fds_5_last"][0] == res["sim_fds_5_last"][1]
    res["census_complete"] = accounted == loaded and (hand == 0 or done < a.loads)
    if a.json:
        print(json.dumps({"summary": res, "loads": rows, "runs": [r["rows"] for r in runs] if len(runs) > 1 else None}, indent=1))
    cmd = "bench/bench_soak.py" + ("" if (a.loads, a.parts, a.seed) == (50, "connecting_rod:5", 3) else
                                   f" --loads {a.loads} --parts {a.parts} --seed {a.seed}")
    cmd += f" --minutes {a.minutes:g}" if a.minutes is not None else ""
    cmd += " --varied-piles" if a.varied_piles else ""
    cmd += f" --repeat {a.repeat}" if a.repeat > 1 else ""
    pct = lambda v: f"{v:+.1f} %" if v is not None else "n/a"  # noqa: E731
    trend = lambda d: f"{d[0]:+.1f} ± {d[1]:.1f}" if d is not None else "n/a"  # noqa: E731
    la = [v for r in rows for v in r.get("load_avg_runs", [r["load_avg_1min"]])]
    least = "" if spread is None else f", each load's least of {spread['runs']} runs"
    mark_raw, mark_ref = ("| ±2 % |", "| |") if spread is not None else ("| |", "| ±2 % |")
    block = "\n".join([
        BEGIN, "",
        f"Measured by `.venv/bin/python {cmd}`: {done} of {a.loads} loads of {a.parts} per bin (seed {a.seed}; "
        + ("a new pile each load" if a.varied_piles else "the first load's piles dropped again each load") + ") "
        f"through one holdsited and one holdsite-sim over UDP, {wall:.0f} s of wall time; holdsited exit {ctl_rc}, "
        f"holdsite-sim exit {sim_rc}; the machine's 1-minute load average at the loads' ends "
        f"{min(la):.1f}-{max(la):.1f} on {os.cpu_count()} cores"
        + ("" if spread is None else
           f"; run {spread['runs']} times, each load's CPU taken as its least over the runs that did that load as the first "
           f"did (the same removed, cycles, attempts and simulated time): "
           + ("all did every load" if all(x is None for x in spread["parted_at"]) else
              "runs 2-" + str(spread["runs"]) + " parted from the first at loads "
              + ", ".join("never" if x is None else str(x) for x in spread["parted_at"])
              + f", so at least {spread['runs_behind_min']} runs are behind each load")
           + f" (the sim's largest CPU over its least, per load: median {spread['sim_cpu_max_over_min_median']:.2f}, "
           f"at most {spread['sim_cpu_max_over_min_largest']:.2f})")
        + (f" (load {', '.join(str(r['load']) for r in unsampled)} counted but not sampled: a daemon had exited)" if unsampled else "")
        + ".", "",
        "| measure | holdsited | holdsite-sim | flat means |",
        "|---|---|---|---|",
        f"| RSS at load 5 → {held[-1]['load']}, MB | {res['ctl_rss_5_last'][0]} → {res['ctl_rss_5_last'][1]} | "
        f"{res['sim_rss_5_last'][0]} → {res['sim_rss_5_last'][1]} | |",
        f"| RSS slope after load 5, MB per 10 loads | {res['ctl_rss_slope_mb_per_10']:.3f} | {res['sim_rss_slope_mb_per_10']:.3f} | < 1 |",
        f"| open descriptors at load 5 → {held[-1]['load']} | {res['ctl_fds_5_last'][0]} → {res['ctl_fds_5_last'][1]} | "
        f"{res['sim_fds_5_last'][0]} → {res['sim_fds_5_last'][1]} | equal |",
        f"| holdsited CPU per image cycle{least}, loads 2-11 → last 10, ms | "
        f"{1e3 * res['ctl_cpu_per_cycle_first10']:.2f} → {1e3 * res['ctl_cpu_per_cycle_last10']:.2f} "
        f"({pct(res['ctl_cpu_per_cycle_change_pct'])}) | " + mark_raw,
        f"| holdsite-sim CPU per image cycle{least}, loads 2-11 → last 10, ms | | "
        f"{1e3 * res['sim_cpu_per_cycle_first10']:.0f} → {1e3 * res['sim_cpu_per_cycle_last10']:.0f} "
        f"({pct(res['sim_cpu_per_cycle_change_pct'])}) " + mark_raw,
        f"| holdsite-sim CPU per simulated second, loads 2-11 → last 10, ms | | "
        f"{1e3 * res['sim_cpu_per_sim_s_first10']:.1f} → {1e3 * res['sim_cpu_per_sim_s_last10']:.1f} "
        f"({pct(res['sim_cpu_per_sim_s_change_pct'])}) | |",
        f"| the reference's CPU (the same fixed work after every load), loads 2-11 → last 10, ms | "
        f"{1e3 * res['ref_cpu_first10']:.0f} → {1e3 * res['ref_cpu_last10']:.0f} ({pct(res['ref_cpu_change_pct'])}) | | (the host's speed) |",
        f"| CPU per image cycle ÷ the reference's, loads 2-11 → last 10 | "
        f"{res['ctl_cpu_per_cycle_per_ref_first10']:.4f} → {res['ctl_cpu_per_cycle_per_ref_last10']:.4f} "
        f"({pct(res['ctl_cpu_per_cycle_per_ref_change_pct'])}) | "
        f"{res['sim_cpu_per_cycle_per_ref_first10']:.3f} → {res['sim_cpu_per_cycle_per_ref_last10']:.3f} "
        f"({pct(res['sim_cpu_per_cycle_per_ref_change_pct'])}) " + mark_ref,
        f"| its trend over loads 2-{rows[-1]['load']}, % per 10 loads (95 % interval) | "
        f"{trend(res['ctl_cpu_per_cycle_per_ref_drift_pct_per_10'])} | {trend(res['sim_cpu_per_cycle_per_ref_drift_pct_per_10'])} | |",
        f"| trend of CPU per image cycle over loads 2-{rows[-1]['load']}, % per 10 loads (95 % interval) | "
        f"{trend(res['ctl_cpu_per_cycle_drift_pct_per_10'])} | {trend(res['sim_cpu_per_cycle_drift_pct_per_10'])} | |",
        f"| trend of the sim's CPU per simulated second, % per 10 loads (95 % interval) | | "
        f"{trend(res['sim_cpu_per_sim_s_drift_pct_per_10'])} | |",
        *([f"| the sim's work per image cycle, loads 2-11 → last 10: contact joints made; parts awake and touching, "
           f"summed over the steps | | {res['contact_joints_per_cycle_first10']:.0f} → {res['contact_joints_per_cycle_last10']:.0f} "
           f"({pct(res['contact_joints_per_cycle_change_pct'])}); {res['awake_part_steps_per_cycle_first10']:.0f} → "
           f"{res['awake_part_steps_per_cycle_last10']:.0f} ({pct(res['awake_part_steps_per_cycle_change_pct'])}) | (the work) |",
           f"| holdsite-sim CPU per contact joint ÷ the reference's, loads 2-11 → last 10 (× 10⁶) | | "
           f"{1e6 * res['sim_cpu_per_contact_per_ref_first10']:.2f} → {1e6 * res['sim_cpu_per_contact_per_ref_last10']:.2f} "
           f"({pct(res['sim_cpu_per_contact_per_ref_change_pct'])}) | |"] if "sim_cpu_per_contact_per_ref_change_pct" in res else []),
        f"| wall time per image cycle, loads 2-11 → last 10, s | {res['wall_per_cycle_first10']:.3f} → {res['wall_per_cycle_last10']:.3f} "
        f"({pct(res['wall_per_cycle_change_pct'])}) | | ±2 % |",
        f"| simulated time per image cycle, loads 2-11 → last 10, s | {res['sim_per_cycle_first10']:.2f} → "
        f"{res['sim_per_cycle_last10']:.2f} ({pct(res['sim_per_cycle_change_pct'])}) | | " + ("(the piles differ)" if a.varied_piles else "(the same piles)") + " |",
        "",
        f"Census at the sim's exit: {loaded} parts loaded, {accounted} accounted for ({sites} at the sites, {out} fallen out of the "
        f"cell, {res['parts_left']} left in the bins, {hand} in the hand); holdsited counted {res['parts_removed']} removed; "
        f"{res['parts_in_world_at_end']} parts still in the sim's physics world at its exit.",
        "", END])
    print(block)
    if not a.no_docs:
        text = DOCS.read_text()
        if BEGIN in text:
            i, j = text.index(BEGIN), text.index(END) + len(END)
            DOCS.write_text(text[:i] + block + text[j:])
        else:
            DOCS.write_text(text.replace("## Not covered", "## Soak\n\n" + block + "\n\n## Not covered"))
        print(f"rewrote {DOCS}", file=sys.stderr)
    return 0 if res["census_complete"] and res["flat_memory"] and res["flat_fds"] and res["flat_cpu_per_cycle"] else 1


if __name__ == "__main__":
    sys.exit(main())
