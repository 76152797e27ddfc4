"""The session runner's executors measured back to back on one commit: sessions per second with 1
and 2 workers (small sessions), and the wall time of the real 10-load campaign
(`holdsite campaign --parts connecting_rod --methods pj --loads 10`), with the machine's load
average beside each figure (a shared machine: the figures move with it). Each figure is measured
in a fresh process, so that no executor inherits another's warm caches or worker processes.

    .venv/bin/python bench/bench_campaign.py                       # every executor this commit has
    .venv/bin/python bench/bench_campaign.py --executors dask --skip-campaign

Executors: ``dask`` (holdsite.sessions' Dask tasks on a LocalCluster the command starts) and,
on the commits that still had it, ``pool`` (the ProcessPoolExecutor it replaced).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
BIN = pathlib.Path(sys.executable).parent

# The sessions/s figure: many small sessions (2 rods in bin A, a minute of sim at most), so that
# the executor's own costs (start-up, submission, pickling, results) are a visible share.
SMALL = dict(parts="connecting_rod:2", sessions=12, max_sim_seconds=60.0)


def executors_here() -> list[str]:
    from holdsite import sessions

    return ["pool", "dask"] if hasattr(sessions, "_Pool") else ["dask"]


def _env(executor: str) -> dict:
    env = dict(os.environ)
    env.pop("HOLDSITE_EXECUTOR", None)
    if executor == "pool":
        env["HOLDSITE_EXECUTOR"] = "pool"
    return env


def _load() -> float:
    return round(os.getloadavg()[0], 2)


_SMALL_RUN = """
import json, sys, time
from holdsite.harness import config_text
from holdsite.sessions import SessionSpec, run_sessions
from holdsite.sim import parse_parts
jobs, n, parts, cap = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], float(sys.argv[4])
specs = [SessionSpec(seed=5000 + k, parts=parse_parts(parts), one_bin=True,
                     config=config_text(f"[session]\\nmax_sim_seconds = {cap}\\n")) for k in range(n)]
t0 = time.perf_counter()
res = run_sessions(specs, jobs=jobs)
wall = time.perf_counter() - t0
bad = [r["error"] for r in res if r.get("error")]
print(json.dumps({"wall_s": wall, "errors": bad, "session_wall_s": sum(r.get("wall_seconds", 0) for r in res)}))
"""


def sessions_per_second(executor: str, jobs: int) -> dict:
    load0 = _load()
    p = subprocess.run([sys.executable, "-c", _SMALL_RUN, str(jobs), str(SMALL["sessions"]), SMALL["parts"],
                        str(SMALL["max_sim_seconds"])], env=_env(executor), capture_output=True, text=True, timeout=1800)
    if p.returncode != 0:
        raise RuntimeError(f"{executor} jobs {jobs}: {p.stderr.strip()[-2000:]}")
    r = json.loads(p.stdout.strip().splitlines()[-1])
    if r["errors"]:
        raise RuntimeError(f"{executor} jobs {jobs}: sessions stopped: {r['errors'][:3]}")
    return {"executor": executor, "workers": jobs, "sessions": SMALL["sessions"], "wall_s": round(r["wall_s"], 2),
            "sessions_per_s": round(SMALL["sessions"] / r["wall_s"], 3),
            "in_session_s": round(r["session_wall_s"], 2), "load_before": load0, "load_after": _load()}


def campaign(executor: str, jobs: int, loads: int) -> dict:
    from holdsite.campaign import table

    with tempfile.TemporaryDirectory(prefix="bench_campaign_") as tmp:
        cmd = [str(BIN / "holdsite"), "campaign", "--parts", "connecting_rod", "--methods", "pj", "--loads", str(loads),
               "--jobs", str(jobs), "--out", tmp, "--no-docs", "--json"]
        load0 = _load()
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=_env(executor), capture_output=True, text=True, timeout=3600)
        wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{executor} campaign: {p.stderr.strip()[-2000:]}")
    rows = json.loads(p.stdout)
    # wall_seconds is the one figure of the table that is not the sessions' outcome.
    same = [{k: v for k, v in r.items() if k != "wall_seconds"} for r in rows]
    return {"executor": executor, "workers": jobs, "loads": loads, "wall_s": round(wall, 1), "load_before": load0,
            "load_after": _load(), "command": " ".join(cmd[1:]).replace(tmp, "TMP"), "rows": same, "table": table(rows)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--executors", default=None, help="comma-separated, of: pool, dask (default: all this commit has)")
    ap.add_argument("--jobs", default="1,2", help="worker counts for sessions/s (default 1,2)")
    ap.add_argument("--campaign-jobs", type=int, default=2, help="workers for the campaign (default 2, the cores)")
    ap.add_argument("--loads", type=int, default=10, help="campaign loads (default 10)")
    ap.add_argument("--skip-campaign", action="store_true")
    ap.add_argument("--skip-small", action="store_true")
    ap.add_argument("--out", default="results/bench_campaign.json")
    a = ap.parse_args(argv)
    have = executors_here()
    execs = have if a.executors is None else [e.strip() for e in a.executors.split(",") if e.strip()]
    bad = [e for e in execs if e not in have]
    if bad or not execs:
        raise SystemExit(f"--executors: {', '.join(bad) or '(empty)'} not on this commit; it has {', '.join(have)}")
    jobs = [int(j) for j in a.jobs.split(",")]
    res = {"command": " ".join(["bench/bench_campaign.py"] + (argv if argv is not None else sys.argv[1:])),
           "commit": subprocess.run(["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"], capture_output=True,
                                    text=True).stdout.strip(),
           "cpus": os.cpu_count(), "small": SMALL, "sessions_per_s": [], "campaign": []}
    # Back to back, executor after executor for each figure, so that both see the same load.
    if not a.skip_small:
        for j in jobs:
            for e in execs:
                r = sessions_per_second(e, j)
                print(f"{e:>5} {j} worker(s): {r['sessions_per_s']:.3f} sessions/s ({r['sessions']} in {r['wall_s']} s; "
                      f"load {r['load_before']} -> {r['load_after']})", file=sys.stderr, flush=True)
                res["sessions_per_s"].append(r)
    if not a.skip_campaign:
        for e in execs:
            r = campaign(e, a.campaign_jobs, a.loads)
            print(f"{e:>5} campaign {a.loads} loads, {a.campaign_jobs} workers: {r['wall_s']} s "
                  f"(load {r['load_before']} -> {r['load_after']})\n{r['table']}", file=sys.stderr, flush=True)
            res["campaign"].append(r)
        if len(res["campaign"]) > 1:
            res["same_table"] = all(c["rows"] == res["campaign"][0]["rows"] for c in res["campaign"][1:])
            print(f"same table from every executor: {res['same_table']}", file=sys.stderr)
    out = pathlib.Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2))
    print(json.dumps({k: v for k, v in res.items() if k != "campaign"} | {"campaign": [
        {k: v for k, v in c.items() if k not in ("rows", "table")} for c in res["campaign"]]}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
