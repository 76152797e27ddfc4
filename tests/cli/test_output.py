"""Where the commands' output goes (docs/cli.md, "Output and exit codes"): stdout holds only the
result, progress goes to stderr, a bar only on a terminal and never backwards; a reader that goes
away ends a command quietly with exit code 141; outputs that could grow without bound are capped;
results files are written only where asked."""

from __future__ import annotations

import fcntl
import os
import pty
import re
import resource
import select
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import numpy as np
import pytest

from holdsite import write_image
from conftest import NO_MULTICAST, on_the_bus, udp_works  # noqa: E402

BIN = Path(sys.executable).parent
HOLDSITE = str(BIN / "holdsite")
PICK = re.compile(r"t=\s*[\d.]+ s  bin [AB]  image\s+\d+  attempt \d")


def _closed_pipe() -> int:
    """The writing end of a pipe whose reader has already gone (as after `| head -1` has exited)."""
    r, w = os.pipe()
    os.close(r)
    return w


def _png_size(path) -> tuple[int, int]:
    head = Path(path).read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


# --- holdsite run: stdout, stderr, the bar -------------------------------------------------------


def test_run_prints_only_the_summary_on_stdout_and_the_picks_on_stderr(tmp_path):
    p = subprocess.run([HOLDSITE, "run", "--seed", "0", "--parts", "connecting_rod:2", "--out", tmp_path / "o"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode in (0, 3), p.stderr
    assert p.stdout.startswith("Table II"), p.stdout[:200]
    assert not PICK.search(p.stdout)
    assert len(PICK.findall(p.stderr)) >= 3
    # Not a terminal: plain lines, no bar (a bar redraws itself with carriage returns).
    assert "\r" not in p.stderr and "out of the bins" not in p.stderr


def test_run_quiet_prints_no_progress(tmp_path):
    p = subprocess.run([HOLDSITE, "run", "--seed", "0", "--parts", "connecting_rod:1", "--out", tmp_path / "o", "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode in (0, 3), p.stderr
    assert not PICK.search(p.stderr) and not PICK.search(p.stdout)


def test_the_bar_is_on_a_terminal_and_never_goes_back(tmp_path):
    # Seed 0 with four rods a bin: a delivered rod bounces off its receiving site (the count of
    # parts at the sites falls by one), which made the bar go back before it counted the parts
    # out of the bins.
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))  # a terminal of 120 columns
    p = subprocess.Popen([HOLDSITE, "run", "--seed", "0", "--parts", "connecting_rod:4", "--out", str(tmp_path / "o")],
                         stdout=subprocess.PIPE, stderr=slave, text=True)
    os.close(slave)
    err = b""
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        ready, _, _ = select.select([master], [], [], 1.0)
        if ready:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not chunk:
                break
            err += chunk
        elif p.poll() is not None:
            break
    out, _ = p.communicate(timeout=60)
    os.close(master)
    assert p.returncode == 0, err[-2000:]
    text = err.decode(errors="replace")
    counts = [int(n) for n in re.findall(r"\| *(\d+)/8 \[", text)]  # tqdm: "desc:  38%|███▊      | 3/8 [00:01<..."
    assert len(counts) >= 4, text[-2000:]
    assert counts == sorted(counts), counts
    assert max(counts) == 8
    assert "out of the bins" in text
    assert len(PICK.findall(text)) >= 4          # the pick lines go to the terminal too, above the bar
    assert out.startswith("Table II") and not PICK.search(out)


# --- a reader that goes away ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_image(tmp_path_factory):
    d = tmp_path_factory.mktemp("img")
    img = np.full((64, 64), 20, np.uint8)
    img[30:34, 10:54] = 200
    write_image(str(d / "bar.png"), img)
    return d / "bar.png"


def test_a_closed_stdout_ends_quietly_with_141(tmp_path, small_image):
    for argv in (["detect", str(small_image)],
                 ["run", "--seed", "0", "--parts", "connecting_rod:1", "--out", str(tmp_path / "o"), "--quiet"]):
        w = _closed_pipe()
        try:
            p = subprocess.run([HOLDSITE, *argv], stdout=w, stderr=subprocess.PIPE, text=True, timeout=300)
        finally:
            os.close(w)
        assert p.returncode == 141, (argv, p.stderr)
        assert p.stderr == "", (argv, p.stderr)   # no traceback, no "error: Broken pipe"


@pytest.mark.parametrize("mode", ["in-process", pytest.param("processes", marks=on_the_bus)])
def test_a_closed_stderr_stops_the_session_quietly_with_141(tmp_path, mode):
    extra = []
    if mode == "processes":
        if not udp_works():
            pytest.skip(NO_MULTICAST)
        import random

        extra = ["--processes", "--lcm-url", f"udpm://239.255.76.67:{random.randint(7700, 7990)}?ttl=0"]
    w = _closed_pipe()
    try:
        p = subprocess.run([HOLDSITE, "run", "--seed", "0", "--parts", "connecting_rod:2", "--out", str(tmp_path / "o"),
                            *extra], stdout=subprocess.PIPE, stderr=w, text=True, timeout=300)
    finally:
        os.close(w)
    assert p.returncode == 141 and p.stdout == ""


# --- detect --overlay ----------------------------------------------------------------------------


@pytest.mark.parametrize("shape, size, note", [
    ((128, 128), (512, 512), False),       # enlarged 4x, as always
    ((300, 700), (1400, 600), True),       # enlarged 2x: 4x would be 2800 px wide
    ((1000, 2600), (1300, 500), True),     # longer than the cap itself: drawn at size, halved
])
def test_the_overlay_keeps_within_2048_px(tmp_path, shape, size, note):
    img = np.full(shape, 20, np.uint8)
    img[shape[0] // 2 - 2:shape[0] // 2 + 2, 20:120] = 200
    write_image(str(tmp_path / "in.png"), img)
    p = subprocess.run([HOLDSITE, "detect", tmp_path / "in.png", "--overlay", tmp_path / "ov.png"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert _png_size(tmp_path / "ov.png") == size
    assert ("note:" in p.stderr and "in.png" in p.stderr and "2048" in p.stderr) == note


def test_the_overlay_of_a_4000_px_image_is_bounded(tmp_path):
    rng = np.random.default_rng(7)
    img = (rng.random((4000, 4000)) * 30).astype(np.uint8)
    img[2000:2007, 1000:1300] = 210
    write_image(str(tmp_path / "big.png"), img)
    # The peak memory of the command alone, measured by a wrapper process of its own.
    probe = ("import resource, subprocess, sys; r = subprocess.run(sys.argv[1:]).returncode; "
             "print(r, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    p = subprocess.run([sys.executable, "-c", probe, HOLDSITE, "detect", str(tmp_path / "big.png"),
                        "--overlay", str(tmp_path / "ov.png")], capture_output=True, text=True, timeout=300)
    rc, max_rss_kb = map(int, p.stdout.split()[-2:])
    assert rc == 0, p.stderr
    assert max(_png_size(tmp_path / "ov.png")) <= 2048
    assert (tmp_path / "ov.png").stat().st_size < 20e6          # 163 MB and more before
    assert max_rss_kb < 700_000, max_rss_kb                     # 1.9 GB before; the detection alone takes ~220 MB


# --- holdsite analyze: no results file outside the project -----------------------------------------


def test_analyze_writes_no_results_file_outside_a_checkout(tmp_path):
    work = tmp_path / "elsewhere"
    work.mkdir()
    p = subprocess.run([HOLDSITE, "analyze", "bandwidth", "--out", "plots"], cwd=work, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert not (work / "docs").exists()
    assert "not in a holdsite checkout" in p.stderr and "--docs" in p.stderr
    # Asked for, it is written where asked.
    p = subprocess.run([HOLDSITE, "analyze", "bandwidth", "--out", "plots", "--docs", "mine.md"], cwd=work,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "<!-- BEGIN bandwidth -->" in (work / "mine.md").read_text()


def test_analyze_in_a_checkout_rewrites_its_results_file(tmp_path):
    root = tmp_path / "holdsite"
    (root / "docs").mkdir(parents=True)
    (root / "pyproject.toml").write_text('[project]\nname = "holdsite"\nversion = "0"\n')
    (root / "docs" / "results.md").write_text("# Results\n\nkept\n")
    sub = root / "results"
    sub.mkdir()
    p = subprocess.run([HOLDSITE, "analyze", "bandwidth", "--out", "plots"], cwd=sub, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    text = (root / "docs" / "results.md").read_text()
    assert "kept" in text and "<!-- BEGIN bandwidth -->" in text
    assert not (sub / "docs").exists()
    # Another project's pyproject.toml is not a holdsite checkout.
    other = tmp_path / "other"
    (other / "docs").mkdir(parents=True)
    (other / "pyproject.toml").write_text('[project]\nname = "something-else"\n')
    p = subprocess.run([HOLDSITE, "analyze", "bandwidth", "--out", "plots"], cwd=other, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0 and not (other / "docs" / "results.md").exists()


def test_results_file_rule():
    from holdsite.analysis.results_doc import project_results, results_file

    assert results_file("x.md", no_docs=True) is None
    assert results_file("x.md") == "x.md"
    here = Path(__file__).resolve().parent
    assert project_results(here) == here.parents[1] / "docs" / "results.md"   # this checkout
    assert project_results("/") is None


def test_campaign_prints_its_table_on_stdout_and_one_plain_line_per_session_on_stderr(tmp_path):
    cfg = tmp_path / "short.toml"
    cfg.write_text("[session]\nmax_sim_seconds = 60.0\n")
    p = subprocess.run([HOLDSITE, "campaign", "--parts", "connecting_rod", "--methods", "pj", "--arms", "designed", "--loads", "2",
                        "--per-bin", "1", "--jobs", "1", "--config", str(cfg), "--out", str(tmp_path / "camp")], cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    session_line = re.compile(r"connecting_rod +designed seed 1000: ")
    assert session_line.search(p.stderr) and not session_line.search(p.stdout)
    assert "| connecting_rod | designed |" in p.stdout
    assert "\r" not in p.stderr                                  # no bar: stderr is not a terminal
    assert not (tmp_path / "docs").exists() and "not in a holdsite checkout" in p.stderr
