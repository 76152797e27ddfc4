"""The cycle under the LSI-2 timing model: analysis time per image, time per piece, arm share.

The paper (Section VI-C): analysis alone took about 5 s; the whole cycle about 9 s per piece,
dominated by arm motion — "even if the image analysis was performed in no time at all, the
reduction in cycle time would be negligible". We run the same seeded session twice: with the
vision charged by the LSI-2 model, and with the vision free; the arm-bound claim is that the
time per piece changes by little.
"""

from __future__ import annotations

import time

PAPER = {"analysis_seconds": 5.0, "seconds_per_piece": 9.0}


def measure(seed: int, part: str, per_bin: int, cycles: int | None, cpu: dict, config: str = "") -> dict:
    from ..harness import Session, config_text, steady_cycle

    t0 = time.perf_counter()
    s = Session(seed=seed, parts={part: per_bin}, config=config_text(config, extra={"cpu": cpu}))
    n = 0
    while s.run_cycle():
        n += 1
        if cycles is not None and n >= cycles:
            break
    summary = s.summary()
    analyses = [m.analysis_seconds for b in ("A", "B") for m in s.vision[b]]
    st = s.stats()
    session = max(0.0, st["end_seconds"] - st["start_seconds"]) if st["start_seconds"] >= 0 else 0.0
    if session == 0.0:
        session = s.now
    removed = summary["parts_removed"]
    return {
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
        "steady_seconds_per_piece": steady_cycle(s.trace())["seconds_per_piece"] or float("nan"),
        "wall_seconds": time.perf_counter() - t0,
    }


def run(seed: int = 1000, part: str = "connecting_rod", per_bin: int = 20, cycles: int | None = 30) -> list[dict]:
    lsi2 = measure(seed, part, per_bin, cycles, {"model": "lsi2"})
    free = measure(seed, part, per_bin, cycles, {"model": "ops", "ns_per_op": 0.0})
    lsi2["label"], free["label"] = "LSI-2 model", "vision free"
    return [lsi2, free]


def format_table(rows: list[dict]) -> str:
    lines = ["| vision cost | images | parts removed | analysis per image, s (mean / max) | time per piece, s | "
             "dual-bin cycle, s per piece | arm share | vision overruns |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['images']} | {r['parts_removed']} | {r['analysis_seconds_mean']:.2f} / "
                     f"{r['analysis_seconds_max']:.2f} | {r['seconds_per_piece']:.2f} | {r['steady_seconds_per_piece']:.2f} | "
                     f"{r['arm_share']:.2f} | "
                     f"{r['vision_overruns']} |")
    lines.append(f"| paper (LSI-2) | — | — | about {PAPER['analysis_seconds']:g} | about {PAPER['seconds_per_piece']:g} | — | "
                 "dominant | — |")
    a, b = rows[0]["seconds_per_piece"], rows[1]["seconds_per_piece"]
    if a == a and b == b and b > 0:
        lines += ["", f"Making the vision free changes the time per piece by {100 * (a - b) / a:+.1f} % "
                      f"({a:.2f} s → {b:.2f} s) over the whole run"]
        c, d = rows[0]["steady_seconds_per_piece"], rows[1]["steady_seconds_per_piece"]
        if c == c and d == d and c > 0:
            lines[-1] += f", and by {100 * (c - d) / c:+.1f} % in the dual-bin cycle ({c:.2f} s → {d:.2f} s)."
        else:
            lines[-1] += "."
    return "\n".join(lines)
