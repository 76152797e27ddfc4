"""`holdsite-bench-vision --kernels`, the harmonic kernels' timing per window (docs/results.md)."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path


def test_kernels_mode_reports_every_window_of_the_size_table():
    exe = shutil.which("holdsite-bench-vision") or str(Path(sys.executable).with_name("holdsite-bench-vision"))
    assert os.path.exists(exe), "holdsite-bench-vision is not installed beside the interpreter (the wheel installs it)"
    p = subprocess.run([exe, "--kernels", "--reps", "20"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    rows = json.loads(p.stdout)["kernels"]
    assert [(r["W"], r["Lm"], r["Lp"]) for r in rows] == [(3, 1, 1), (9, 4, 7), (15, 6, 9), (21, 8, 13), (31, 12, 19),
                                                          (41, 16, 25)]
    assert all(r["ns_per_candidate"] > 0 for r in rows)
    # The kernels read the window's disc: the radius grows with the window, and so does the time.
    assert [r["radius"] for r in rows] == sorted(r["radius"] for r in rows)
    assert rows[-1]["ns_per_candidate"] > rows[0]["ns_per_candidate"]


def test_gathers_mode_times_a_gather_against_scalar_loads():
    exe = shutil.which("holdsite-bench-vision") or str(Path(sys.executable).with_name("holdsite-bench-vision"))
    p = subprocess.run([exe, "--gathers"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    g = json.loads(p.stdout)["gathers"]
    if g is None:  # no AVX2 on this machine: nothing to compare
        return
    # Eight loads of 4 bytes take at least a few cycles either way: a figure near zero would mean
    # the compiler removed the loop being timed.
    assert g["gather_ns"] > 0.5 and g["scalar_ns"] > 0.5, g


def test_bench_vision_table_names_the_gather_cost():
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    try:
        import bench_vision
    finally:
        sys.path.pop(0)
    assert "one 8-lane gather 12.3 ns, eight scalar loads into a vector 7.0 ns" in bench_vision.gathers_note(
        {"gathers": {"gather_ns": 12.27, "scalar_ns": 7.04}})
    assert bench_vision.gathers_note({"gathers": None}) == "" and bench_vision.gathers_note({}) == ""
