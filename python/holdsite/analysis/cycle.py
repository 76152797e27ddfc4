"""The cycle under the LSI-2 timing model: analysis time per image, time per piece, arm share.

The paper (Section VI-C): analysis alone took about 5 s; the whole cycle about 9 s per piece,
dominated by arm motion — "even if the image analysis was performed in no time at all, the
reduction in cycle time would be negligible". We run the same seeded session twice: with the
vision charged by the LSI-2 model, and with the vision free; the arm-bound claim is that the
time per piece changes by little.

Two runs make different picks, though: another timing is another physics, so the attempts per
piece and their outcomes differ, and over 30–40 image cycles that moves the time per piece by
more than 5 % either way. The paired measure is the LSI-2 run's own waits on the vision
(harness.vision_waits): the arm's dispatch waits behind a slice or quantum in progress and its
waits for an analysis not ready (overruns). Free vision has none, so their share of the cycle is
what free vision would save on the same picks.
"""

from __future__ import annotations

import functools

PAPER = {"analysis_seconds": 5.0, "seconds_per_piece": 9.0}


def _measure(cpu: dict, s) -> dict:
    """The figures of one run (a harness.Session stopped after its image cycles), as ``extract``
    of holdsite.sessions."""
    from ..harness import steady_cycle, vision_waits

    summary = s.summary()
    trace = s.trace()
    waits = vision_waits(trace)
    analyses = [m.analysis_seconds for b in ("A", "B") for m in s.vision[b]]
    st = s.stats()
    session = max(0.0, st["end_seconds"] - st["start_seconds"]) if st["start_seconds"] >= 0 else 0.0
    if session == 0.0:
        session = s.now
    removed = summary["parts_removed"]
    return {"cycle": {
        "cpu": cpu,
        "image_cycles": summary["image_cycles"],
        "images": summary["images"],
        "analysis_seconds_mean": sum(analyses) / len(analyses) if analyses else 0.0,
        "analysis_seconds_max": max(analyses) if analyses else 0.0,
        "parts_removed": removed,
        "session_seconds": session,
        "seconds_per_piece": session / removed if removed else float("nan"),
        "arm_share": summary["arm_seconds"] / session if session > 0 else float("nan"),
        "vision_overruns": summary["vision_overruns"],
        # Both bins going, from the first attempt to the first empty bin: the paper's cycle,
        # without the start-up analysis and the one-bin tail (where each analysis is waited for).
        "steady_seconds_per_piece": steady_cycle(trace)["seconds_per_piece"] or float("nan"),
        "steady_seconds": waits["seconds"],
        "steady_pieces": waits["pieces"],
        "steady_attempts_per_piece": waits["attempts"] / waits["pieces"] if waits["pieces"] else float("nan"),
        "vision_wait_seconds_per_piece": waits["seconds_per_piece"] if waits["seconds_per_piece"] is not None else float("nan"),
        "vision_wait_share": waits["share"] if waits["share"] is not None else float("nan"),
        "dispatch_wait_seconds": waits["dispatch_seconds"],
        "overrun_wait_seconds": waits["overrun_seconds"],
        "max_arm_wait_seconds": s.controller.max_arm_wait_us * 1e-6,
    }}


RUNS = (("LSI-2 model", {"model": "lsi2"}), ("vision free", {"model": "ops", "ns_per_op": 0.0}))


def run(seeds: list[int], part: str = "connecting_rod", per_bin: int = 20, cycles: int | None = 30,
        config: str = "", jobs: int | None = None, scheduler: str | None = None) -> list[dict]:
    """LSI-2 and free vision on each seed: rows in that order (seed, then LSI-2 before free)."""
    from ..harness import config_text
    from ..sessions import SessionSpec, run_sessions

    specs = [SessionSpec(seed=seed, parts={part: per_bin}, config=config_text(config, extra={"cpu": cpu}), cycles=cycles,
                         extract=functools.partial(_measure, cpu), label={"label": label})
             for seed in seeds for label, cpu in RUNS]
    results = run_sessions(specs, jobs=jobs, scheduler=scheduler)
    rows = []
    for r in results:
        # A session that stopped early is a row too, with what it did before it stopped.
        row = r.get("cycle") or _measure_missing(r)
        row["wall_seconds"] = r["wall_seconds"]
        row["label"], row["seed"] = r["label"], r["seed"]
        row["verdict"], row["failure"] = r["verdict"], r.get("failure") or ""
        row["parts_left"] = r.get("parts_left")
        rows.append(row)
    return rows


def _measure_missing(r: dict) -> dict:
    """The row of a session whose figures could not be taken (it stopped before they existed)."""
    nan = float("nan")
    return {"cpu": {}, "image_cycles": r.get("image_cycles", 0), "images": r.get("images", 0),
            "analysis_seconds_mean": nan, "analysis_seconds_max": nan, "parts_removed": r.get("parts_removed", 0),
            "session_seconds": 0.0, "seconds_per_piece": nan, "arm_share": nan, "vision_overruns": 0,
            "steady_seconds_per_piece": nan, "steady_seconds": 0.0, "steady_pieces": 0, "steady_attempts_per_piece": nan,
            "vision_wait_seconds_per_piece": nan, "vision_wait_share": nan, "dispatch_wait_seconds": 0.0,
            "overrun_wait_seconds": 0.0, "max_arm_wait_seconds": 0.0}


def _verdict(r: dict) -> str:
    """The verdict column: a run cut at --cycles is the measurement asked for; a stopped one says why."""
    v = r.get("verdict", "")
    if v == "stopped early":
        return f"stopped early: {r.get('failure', '')}".replace("|", "\\|")
    return "ran its cycles" if v == "cut" else v


def _change(lsi2: float, free: float) -> str:
    """'12.69 s → 11.38 s (−10.3 %)': from the LSI-2 figure to the free one, relative to LSI-2."""
    pct = f" ({100 * (free - lsi2) / lsi2:+.1f} %)" if lsi2 == lsi2 and free == free and lsi2 > 0 else ""
    return f"{lsi2:.2f} s → {free:.2f} s{pct}"


def format_table(rows: list[dict]) -> str:
    seeds = sorted({r.get("seed", 0) for r in rows})
    many = len(seeds) > 1
    lines = [("| seed " if many else "") +
             "| vision cost | images | parts removed | analysis per image, s (mean / max) | time per piece, s | "
             "dual-bin cycle, s per piece | attempts per piece | arm share | arm's waits on the vision, s per piece "
             "(share of the cycle) | longest dispatch wait, ms | vision overruns | verdict |",
             ("|---" if many else "") + "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append((f"| {r.get('seed', '')} " if many else "") +
                     f"| {r['label']} | {r['images']} | {r['parts_removed']} | {r['analysis_seconds_mean']:.2f} / "
                     f"{r['analysis_seconds_max']:.2f} | {r['seconds_per_piece']:.2f} | {r['steady_seconds_per_piece']:.2f} | "
                     f"{r['steady_attempts_per_piece']:.2f} | {r['arm_share']:.2f} | "
                     f"{r['vision_wait_seconds_per_piece']:.3f} ({100 * r['vision_wait_share']:.2f} %) | "
                     f"{1e3 * r['max_arm_wait_seconds']:.0f} | {r['vision_overruns']} | {_verdict(r)} |")
    lines.append(("| — " if many else "") +
                 f"| paper (LSI-2) | — | — | about {PAPER['analysis_seconds']:g} | about {PAPER['seconds_per_piece']:g} | — | — | "
                 "dominant | — | — | — | — |")
    lsi2 = [r for r in rows if r["label"] == "LSI-2 model"]
    free = [r for r in rows if r["label"] == "vision free"]
    lines.append("")
    for a, b in zip(lsi2, free):
        where = f"Seed {a.get('seed')}: m" if many else "M"
        lines.append(f"{where}aking the vision free takes the time per piece from {_change(a['seconds_per_piece'], b['seconds_per_piece'])} "
                     f"over the whole run, and the dual-bin cycle from {_change(a['steady_seconds_per_piece'], b['steady_seconds_per_piece'])}, "
                     f"with {a['steady_attempts_per_piece']:.2f} against {b['steady_attempts_per_piece']:.2f} attempts per piece: "
                     f"the two runs' picks differ. Paired, on the LSI-2 run's own picks: the arm waited "
                     f"{a['vision_wait_seconds_per_piece']:.3f} s per piece for the vision ({a['dispatch_wait_seconds']:.2f} s of "
                     f"dispatch waits and {a['overrun_wait_seconds']:.2f} s of overruns in the dual-bin cycle), "
                     f"{100 * a['vision_wait_share']:.2f} % of it: what free vision saves on the same picks.")
        lines.append("")
    if many:
        def pooled(rs):
            pieces = sum(r["steady_pieces"] for r in rs)
            return sum(r["steady_seconds"] for r in rs) / pieces if pieces else float("nan")
        wait = sum(r["dispatch_wait_seconds"] + r["overrun_wait_seconds"] for r in lsi2)
        total = sum(r["steady_seconds"] for r in lsi2)
        lines.append(f"Over the {len(seeds)} seeds ({sum(r['steady_pieces'] for r in lsi2)} and "
                     f"{sum(r['steady_pieces'] for r in free)} pieces in the dual-bin cycle): making the vision free takes it "
                     f"from {_change(pooled(lsi2), pooled(free))} per piece; the arm's waits on the vision are "
                     f"{100 * wait / total:.2f} % of the LSI-2 cycle.")
    return "\n".join(lines).rstrip()
