#!/usr/bin/env python3
"""Vision latency: the full pipeline beside OpenCV float baselines measured in the same run.

    python bench/bench_vision.py [--reps N] [--sizes 128,512,1024] [--runs 3] [--json] [--docs docs/results.md]

Runs the C++ benchmark `holdsite-bench-vision` (installed with the package) and then, in this
process, the Python call on a 128² pile beside the same detector timed inside C++. Prints the
tables, the issue's targets (#16) with a verdict each, the build flags and the machine's load
average before and after. Verdicts are ratios measured in one run; absolute times are beside
them, and they move with the load of a shared machine. With --runs N the whole measurement is
made N times and the run whose first size's full-pipeline speed-up over sepFilter2D is the median
of the N is shown (one run, so that every ratio in it pairs figures taken together), with each
run's verdict ratios listed beneath.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

# Issue 16's targets.
FULL_128 = 4.5         # full pipeline, 128², × sepFilter2D
PAPER_128 = 8.0        # the paper's list (rank = magnitude), 128²
STRIDE1_128 = 2.0      # stride 1, 128²
P99_OVER_MEDIAN = 2.0  # 128²
LARGE = 6.0            # 512² and 1024², one thread
FLAT = 1.3             # largest / smallest median over the six windows, clearance on
U16 = 1.2              # 16-bit time / 8-bit time
THREADS = 1.7          # one thread / two threads, 1024² and up
PYTHON_US = 3.0        # holdsite.detect − the C++ figure, µs


def find_exe() -> str:
    exe = shutil.which("holdsite-bench-vision") or str(Path(sys.executable).with_name("holdsite-bench-vision"))
    if not os.path.exists(exe):
        sys.exit("holdsite-bench-vision not found: install the package first (make setup)")
    return exe


def verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def python_call(reps: int) -> dict:
    """holdsite.detect and Detector.detect from Python against Detector.timings (the same detector
    and image timed inside C++), in alternating rounds so that the load hits all three alike."""
    import holdsite
    from holdsite import synthetic as syn

    img = syn.render_bars((128, 128), syn.random_pile((128, 128), n=10, seed=3), c_w=3.0, noise=2.0, seed=3)
    cfg = holdsite.DetectorConfig(W=9, Lm=4, Lp=7, S=5, T=10.0, D=10.0, stride=2, rank="clearance", candidates=16)
    det = holdsite.Detector(cfg, img.shape)
    holdsite.detect(img, cfg)
    cpp, direct, top = [], [], []
    rounds = 20
    for _ in range(rounds):
        cpp += det.timings(img, reps // rounds)
        for _ in range(reps // rounds):
            a = time.perf_counter()
            det.detect(img)
            direct.append((time.perf_counter() - a) * 1e6)
        for _ in range(reps // rounds):
            a = time.perf_counter()
            holdsite.detect(img, cfg)
            top.append((time.perf_counter() - a) * 1e6)
    return {"cpp": statistics.median(cpp), "Detector.detect": statistics.median(direct),
            "holdsite.detect": statistics.median(top), "samples": len(cpp)}


def speedup(data) -> float:
    first = data["sizes"][0]
    return first["sepFilter2D"][0] / first["holdsite"][0]


def run_ratios(data) -> str:
    """One run's verdict ratios, for the line that lists every run."""
    parts = []
    for r in data["sizes"]:
        sep = r["sepFilter2D"][0]
        parts.append(f"{r['n']}² full {sep / r['holdsite'][0]:.2f}×, list {sep / r['holdsite_magnitude'][0]:.2f}×, "
                     f"stride 1 {sep / r['holdsite_stride1'][0]:.2f}×, 16-bit {r['holdsite_u16'][0] / r['holdsite'][0]:.2f}")
        if r.get("holdsite_threads2"):
            parts.append(f"threads {r['holdsite_threads1'][0] / r['holdsite_threads2'][0]:.2f}×")
    meds = [w["holdsite"][0] for w in data["windows"]]
    parts.append(f"flatness {max(meds) / min(meds):.2f}")
    return "; ".join(parts)


def gathers_note(data) -> str:
    """The machine's cost of an 8-lane AVX2 gather against eight scalar loads into a vector: where
    the microcode mitigates Gather Data Sampling the first is several times the second, which moves
    every ratio against OpenCV (the band reads use the loads; docs/vision.md, "Speed")."""
    g = data.get("gathers")
    if not g:
        return ""
    return (f"; one 8-lane gather {g['gather_ns']:.1f} ns, eight scalar loads into a vector "
            f"{g['scalar_ns']:.1f} ns (`holdsite-bench-vision --gathers`)")


def table(data, py, load_before, load_after, runs=None) -> str:
    what = f"{data['reps']} repetitions" + (f"; the median of {len(runs)} runs (by the first size's full × sep)"
                                            if runs and len(runs) > 1 else "")
    lines = [f"build flags: {data['flags']} (AVX2 kernels picked at run time; OpenCV single thread, "
             f"cv::setNumThreads(1)); {what}; load average (1 min) {load_before:.2f} before, "
             f"{load_after:.2f} after, on {os.cpu_count()} cores" + gathers_note(data),
             "", "Filter (9, 4, 7), stride 2, S 5, clearance ranking of 16, harmonic angles, refinement; one thread "
             "unless stated. Times are medians in µs.", "",
             "| image | full / p99 | paper's list (rank = magnitude) | stride 1 | 16-bit | sepFilter2D | filter2D | "
             "full × sep | list × sep | stride 1 × sep | verdicts |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in data["sizes"]:
        n = r["n"]
        med, p99 = r["holdsite"][0], r["holdsite"][1]
        sep = r["sepFilter2D"][0]
        full_x, list_x, s1_x = sep / med, sep / r["holdsite_magnitude"][0], sep / r["holdsite_stride1"][0]
        u16 = r["holdsite_u16"][0] / med
        v = [f"16-bit {u16:.2f}× ≤ {U16:g}: {verdict(u16 <= U16)}"]
        if n == 128:
            v = [f"full ≥ {FULL_128:g}×: {verdict(full_x >= FULL_128)}", f"list ≥ {PAPER_128:g}×: {verdict(list_x >= PAPER_128)}",
                 f"stride 1 ≥ {STRIDE1_128:g}×: {verdict(s1_x >= STRIDE1_128)}",
                 f"p99 ≤ {P99_OVER_MEDIAN:g}× median: {verdict(p99 <= P99_OVER_MEDIAN * med)}"] + v
        elif n >= 512:
            v = [f"≥ {LARGE:g}×: {verdict(full_x >= LARGE)}"] + v
        lines.append(f"| {n}² | {med:.1f} / {p99:.1f} | {r['holdsite_magnitude'][0]:.1f} | {r['holdsite_stride1'][0]:.1f} | "
                     f"{r['holdsite_u16'][0]:.1f} | {sep:.1f} | {r['filter2D'][0]:.0f} | {full_x:.2f}× | {list_x:.2f}× | "
                     f"{s1_x:.2f}× | {'; '.join(v)} |")
    thr = [r for r in data["sizes"] if r.get("holdsite_threads2")]
    if thr:
        lines += ["", "Row bands over threads (the pool made when the detector is configured):", "",
                  "| image | one thread | two threads | speed-up | verdict | the caller's own CPU per frame, one / two threads |",
                  "|---|---|---|---|---|---|"]
        for r in thr:
            one, two = r["holdsite_threads1"][0], r["holdsite_threads2"][0]
            c1, c2 = r.get("caller_cpu_threads1"), r.get("caller_cpu_threads2")
            cpu = f"{c1:.0f} / {c2:.0f} µs ({c2 / c1:.0%})" if c1 and c2 else "—"
            lines.append(f"| {r['n']}² | {one:.0f} | {two:.0f} | {one / two:.2f}× | ≥ {THREADS:g}×: {verdict(one / two >= THREADS)} | {cpu} |")
        lines += ["", "The caller's CPU time shows how much of a two-thread frame the calling thread computed itself (it "
                  "computes any block its worker has not begun): near 50 % the worker had a core, near 100 % it did not."]
    lines += ["", "Latency against window size at 256², full pipeline (clearance on):", "",
              "| (W, Lm, Lp) | holdsite median / p99 µs | sepFilter2D median µs | speed-up |", "|---|---|---|---|"]
    for r in data["windows"]:
        lines.append(f"| ({r['W']}, {r['Lm']}, {r['Lp']}) | {r['holdsite'][0]:.1f} / {r['holdsite'][1]:.1f} | "
                     f"{r['sepFilter2D'][0]:.1f} | {r['sepFilter2D'][0] / r['holdsite'][0]:.2f}× |")
    meds = [r["holdsite"][0] for r in data["windows"]]
    flat = max(meds) / min(meds)
    lines += ["", f"Largest / smallest median over window sizes: {flat:.2f} (≤ {FLAT:g}: {verdict(flat <= FLAT)}; "
              f"sepFilter2D: {max(r['sepFilter2D'][0] for r in data['windows']) / min(r['sepFilter2D'][0] for r in data['windows']):.2f})."]
    if py:
        over = py["holdsite.detect"] - py["cpp"]
        lines += ["", f"Python call, 128² pile ({py['samples']} calls each, alternating rounds): detect() timed in C++ "
                  f"{py['cpp']:.1f} µs; Detector.detect {py['Detector.detect']:.1f} µs (+{py['Detector.detect'] - py['cpp']:.1f}); "
                  f"holdsite.detect {py['holdsite.detect']:.1f} µs (+{over:.1f}; ≤ {PYTHON_US:g} µs: {verdict(over <= PYTHON_US)})."]
    if runs and len(runs) > 1:
        lines += ["", f"The {len(runs)} runs (the one shown is marked):"] + [
            f"- {'**shown** ' if r is data else ''}{run_ratios(r)}" for r in runs]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=1000)
    ap.add_argument("--sizes", default="128,512,1024")
    ap.add_argument("--python-reps", type=int, default=4000, help="calls per Python measurement (0: skip)")
    ap.add_argument("--runs", type=int, default=1, help="repeat the whole measurement; report each figure's median")
    ap.add_argument("--json", action="store_true", help="print the raw measurements as JSON")
    ap.add_argument("--docs", metavar="PATH", help="rewrite the vision-speed section of this Markdown file")
    args = ap.parse_args()
    if args.runs < 1:
        sys.exit(f"--runs must be >= 1, got {args.runs}")
    load_before = os.getloadavg()[0]
    datas, pys = [], []
    for _ in range(args.runs):
        p = subprocess.run([find_exe(), "--reps", str(args.reps), "--sizes", args.sizes], capture_output=True, text=True)
        if p.returncode != 0:
            sys.stderr.write(p.stderr)
            sys.exit(f"benchmark failed its sanity checks (exit {p.returncode})")
        datas.append(json.loads(p.stdout))
        if args.python_reps > 0:
            pys.append(python_call(args.python_reps))
    order = sorted(range(len(datas)), key=lambda i: speedup(datas[i]))
    shown = order[len(order) // 2]
    data = datas[shown]
    py = pys[shown] if pys else None
    load_after = os.getloadavg()[0]
    if args.json:
        print(json.dumps({"cpp": data, "python": py, "load": [load_before, load_after], "runs": datas}, indent=2))
        return 0
    body = table(data, py, load_before, load_after, datas)
    print(body)
    if args.docs:
        from holdsite.analysis.results_doc import write_section

        runs = f" --runs {args.runs}" if args.runs > 1 else ""
        write_section(args.docs, "vision-speed", f"Command: `python bench/bench_vision.py{runs} --docs docs/results.md`\n\n" + body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
