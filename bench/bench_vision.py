#!/usr/bin/env python3
"""Vision latency: the full pipeline beside OpenCV float baselines measured in the same run.

    python bench/bench_vision.py [--reps N] [--json] [--docs docs/results.md]

Runs the C++ benchmark `holdsite-bench-vision` (installed with the package), prints a table of
median / p99 latencies, the speed-up over cv::sepFilter2D, and the issue's targets with a
verdict. Targets are judged on ratios where the machine's noise would otherwise decide.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

TARGETS = {128: (50.0, 100.0), 512: (1000.0, None)}  # median µs, p99 µs
MIN_SPEEDUP = 2.0


def find_exe() -> str:
    exe = shutil.which("holdsite-bench-vision") or str(Path(sys.executable).with_name("holdsite-bench-vision"))
    if not os.path.exists(exe):
        sys.exit("holdsite-bench-vision not found: install the package first (make setup)")
    return exe


def table(data) -> str:
    lines = [f"build flags: {data['flags']} (single thread; cv::setNumThreads(1)); {data['reps']} repetitions",
             "", "| image | holdsite median / p99 µs | rank = magnitude median | stride 1 median | sepFilter2D median / p99 | filter2D median | naive median | speed-up vs sepFilter2D | target |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in data["sizes"]:
        n = r["n"]
        med, p99 = r["holdsite"][0], r["holdsite"][1]
        speed = r["sepFilter2D"][0] / med
        t = TARGETS.get(n)
        verdict = []
        if t:
            verdict.append(f"median ≤ {t[0]:g}: {'met' if med <= t[0] else 'MISSED'}")
            if t[1]:
                verdict.append(f"p99 ≤ {t[1]:g}: {'met' if p99 <= t[1] else 'MISSED'}")
        verdict.append(f"≥ {MIN_SPEEDUP:g}×: {'met' if speed >= MIN_SPEEDUP else 'MISSED'}")
        naive = "—" if r["naive"] is None else f"{r['naive'][0]:.0f}"
        lines.append(f"| {n}² | {med:.1f} / {p99:.1f} | {r['holdsite_magnitude'][0]:.1f} | {r['holdsite_stride1'][0]:.1f} | {r['sepFilter2D'][0]:.1f} / "
                     f"{r['sepFilter2D'][1]:.1f} | {r['filter2D'][0]:.0f} | {naive} | {speed:.2f}× | {'; '.join(verdict)} |")
    lines += ["", "Latency against window size at 256² (running sums: flat in the window size):", "",
              "| (W, Lm, Lp) | holdsite median / p99 µs | sepFilter2D median µs | speed-up |", "|---|---|---|---|"]
    for r in data["windows"]:
        lines.append(f"| ({r['W']}, {r['Lm']}, {r['Lp']}) | {r['holdsite'][0]:.1f} / {r['holdsite'][1]:.1f} | "
                     f"{r['sepFilter2D'][0]:.1f} | {r['sepFilter2D'][0] / r['holdsite'][0]:.2f}× |")
    meds = [r["holdsite"][0] for r in data["windows"]]
    lines.append("")
    lines.append(f"Largest / smallest median over window sizes: {max(meds) / min(meds):.2f} "
                 f"(sepFilter2D: {max(r['sepFilter2D'][0] for r in data['windows']) / min(r['sepFilter2D'][0] for r in data['windows']):.2f}).")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=1000)
    ap.add_argument("--sizes", default="128,256,512,1024")
    ap.add_argument("--json", action="store_true", help="print the raw measurements as JSON")
    ap.add_argument("--docs", metavar="PATH", help="rewrite the vision-speed section of this Markdown file")
    args = ap.parse_args()
    p = subprocess.run([find_exe(), "--reps", str(args.reps), "--sizes", args.sizes], capture_output=True, text=True)
    if p.returncode != 0:
        sys.stderr.write(p.stderr)
        sys.exit(f"benchmark failed its sanity checks (exit {p.returncode})")
    data = json.loads(p.stdout)
    if args.json:
        print(json.dumps(data, indent=2))
        return 0
    body = table(data)
    print(body)
    if args.docs:
        from holdsite.analysis.results_doc import write_section

        write_section(args.docs, "vision-speed", "Command: `python bench/bench_vision.py --docs docs/results.md`\n\n" + body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
