"""summary.json: one session's figures (Table II shares of image cycles, counts, timing, faults)
from the controller's last statistics (HOLDSITE_STATS) and the cell's last census (HOLDSITE_TRUTH).

Both are messages, so a session in one process (harness.Session) and one of two processes
(``holdsite run --processes``) are summarised by the same code from the same data; the controller
computes the shares p1..p3 and the session time once, here they are only read.

Every session gets one of three verdicts (``verdict``), the same in every command:

- ``stopped early``: the session ended before the controller declared both bins empty (its
  ``failure`` says why: the simulated-time cap, a calibration that failed, a stuck robot, or an
  error in the session runner);
- ``finished``: the controller declared both bins empty, but the sim's census still counts parts
  in a bin (``verdict_reason`` says how many, and what the controller knew when it declared each
  bin empty);
- ``emptied``: finished, and the census agrees: no part is left in a bin (``emptied`` True).

A session its caller ended on purpose after a number of image cycles (``analyze cycle
--cycles``) is none of these: its verdict is ``cut``.
"""

from __future__ import annotations

from collections.abc import Mapping

FAULT_KEYS = ("ignored_messages", "bad_frames", "retransmits", "cell_outages")
STOPPED, FINISHED, EMPTIED, CUT = "stopped early", "finished", "emptied", "cut"
VERDICTS = (STOPPED, FINISHED, EMPTIED)


def verdict(record: Mapping) -> str:
    """The verdict of a summary (or of a runner's record of a session that raised: ``error``)."""
    if record.get("failure") or record.get("error"):
        return STOPPED
    if not record.get("finished"):
        return CUT
    return EMPTIED if record.get("parts_left") == 0 else FINISHED


def empty_reason(lst, both_tools: bool = False, jaws_fit: bool = True) -> str:
    """What the controller knew when it declared a bin empty, from the bin's last analysis
    (a holdsite_list_t): the vision found no uninhibited peak above T, or it found holdsites and
    none could be tried, image after image (the cycle's outside-only rule: each outside the bin
    or out of the hand's reach; with both tools also a tool's sites passed over because its rate
    was below [tools] min_rate and the other tool had none), or the frame
    showed parts but none was proposed, image after image (the cup's tops all remembered
    failures, tilted, or running under other parts: the same rule). ``lst`` is the jaws'
    analysis; with both tools and ``jaws_fit`` false (every part type of [rescore] parts as wide
    as the jaws' opening: their sites are never tried) the bin was the cup's alone, whose
    analysis is not published, so the reason names what the cup may have met."""
    if lst is None:
        return "declared empty with no analysis received"
    if both_tools and not jaws_fit:
        return ("the cup had no site it could try, image after image (it proposed none, or each lay outside the bin or "
                "out of its reach; the jaws were not tried: every part type of [rescore] parts is as wide as their "
                "opening or wider)")
    if not lst.empty and lst.num_holdsites == 0:
        inhibited = int(lst.inhibited_sites)
        return ("parts seen but no holdsite proposed, image after image"
                + (f" ({inhibited} site{'' if inhibited == 1 else 's'} inhibited by the failure memory)" if inhibited else ""))
    if not lst.empty:
        return ("no holdsite could be tried, image after image (each outside the bin or out of the hand's reach"
                + (", or only a tool below [tools] min_rate had one" if both_tools else "") + ")")
    inhibited = int(lst.inhibited_sites)
    return "no holdsite reached T" + (f" ({inhibited} site{'' if inhibited == 1 else 's'} inhibited by the failure memory)"
                                      if inhibited else "")


def verdict_reason(out: Mapping, truth=None) -> str:
    """One line: why the session is not ``emptied`` ("" when it is)."""
    v = out["verdict"]
    if v == STOPPED:
        return out.get("failure") or out.get("error") or ""
    if v == CUT:
        return f"ended by its caller after {out.get('image_cycles')} image cycles"
    if v == EMPTIED:
        return ""
    if out.get("parts_left") is None:
        return "bins not empty: the cell's census (HOLDSITE_TRUTH) was not received, so no part count is known"
    per_bin = f" (A {int(truth.in_bin[0])}, B {int(truth.in_bin[1])})" if truth is not None else ""
    reasons = [r for r in out.get("bin_empty_reasons") or [] if r]
    if len(set(reasons)) == 1:
        why = reasons[0]
    else:
        why = "; ".join(f"{'AB'[b]}: {r}" for b, r in enumerate(out.get("bin_empty_reasons") or []) if r)
    n = out["parts_left"]
    return f"bins not empty: {n} part{'' if n == 1 else 's'} left{per_bin}; {why}"

# cell_truth_t.fallen_by_cause's order (the FALL_* constants; sim::FallCause, docs/sim.md).
FALL_CAUSES = ("knocked_on_descent", "knocked_by_hand", "knocked_by_held_part", "pulled_with_neighbour",
               "dropped_over_bin", "dropped_in_carry", "off_site", "other")


def fallen_by_cause(truth) -> dict | None:
    """The parts out of the cell per cause, every cause named (0 included), or None without a census."""
    if truth is None:
        return None
    return {name: int(truth.fallen_by_cause[k]) for k, name in enumerate(FALL_CAUSES)}


def tool_summary(grasps) -> dict | None:
    """With the tool changer ([arm] hand = "both"): each tool's attempts and successes, the tool
    changes and their simulated seconds, from the attempts' grasp_result_t (their ``tool`` and
    ``change_seconds``); None for a session of one hand."""
    if not any(g.num_tools for g in grasps):
        return None
    out: dict = {"changes": 0, "change_seconds": 0.0}
    for g in grasps:
        t = out.setdefault(g.tool, {"attempts": 0, "successes": 0})
        t["attempts"] += 1
        t["successes"] += int(g.outcome == 0)  # grasp_result_t.SUCCESS
        if g.change_seconds > 0:
            out["changes"] += 1
            out["change_seconds"] += g.change_seconds
    return out


def summarize(stats, truth, *, seed: int, parts: Mapping[str, int], mode: str, wall_seconds: float | None = None,
              last_lists=(None, None), both_tools: bool = False, jaws_fit: bool = True) -> dict:
    """``stats``: a cycle_stats_t (the last one published), ``truth``: a cell_truth_t or None
    (no census received), ``last_lists``: each bin's last holdsite_list_t (or None), for why the
    controller declared a bin empty. docs/cli.md describes every key."""
    cycles = stats.image_cycles
    r1, r2, r3 = stats.removed_at
    session = stats.session_seconds
    p1 = stats.p1
    out = {
        "seed": seed,
        "parts": dict(parts),
        "parts_loaded": 2 * sum(parts.values()),
        "mode": mode,
        "image_cycles": cycles,
        "p1": p1, "p2": stats.p2, "p3": stats.p3,
        "not_removed": stats.not_removed / cycles if cycles else 0.0,
        "within_three": (r1 + r2 + r3) / cycles if cycles else 0.0,
        # What p2 and p3 would be if every attempt succeeded with probability p1 independently.
        "independent_trials": {"p2": p1 - p1 ** 2, "p3": p1 - 2 * p1 ** 2 + p1 ** 3},
        "images": stats.images,
        "attempts": stats.attempts,
        "parts_removed": stats.parts_removed,
        "parts_left": int(truth.in_bin[0] + truth.in_bin[1]) if truth else None,
        "parts_delivered": int(truth.delivered) if truth else None,
        "parts_fallen": int(truth.fallen) if truth else None,
        "parts_fallen_by_cause": fallen_by_cause(truth),
        "parts_in_hand": int(truth.in_hand) if truth else None,
        "parts_total": int(truth.parts_total) if truth else None,
        "double_picks": stats.double_picks,
        "unreachable": stats.unreachable,
        "sim_seconds": session,
        "sim_seconds_per_piece": stats.seconds_per_piece if stats.parts_removed else None,
        "arm_seconds": stats.arm_seconds,
        "arm_share": stats.arm_seconds / session if session > 0 else None,
        "vision_seconds": stats.vision_seconds,
        "vision_overruns": stats.vision_overruns,
        "bin_empty": [bool(b) for b in stats.bin_empty],
        # The message's `finished` also covers a session stopped early; here it means both bins emptied.
        "finished": bool(stats.finished) and not stats.failure,
        "failure": stats.failure,
        "faults": {k: int(getattr(stats, k)) for k in FAULT_KEYS},
        "wall_seconds": wall_seconds,
        "real_time_factor": session / wall_seconds if wall_seconds else None,
        "bin_empty_reasons": [empty_reason(last_lists[b], both_tools, jaws_fit) if stats.bin_empty[b] else "" for b in (0, 1)],
    }
    out["emptied"] = out["parts_left"] == 0 if truth else None
    out["verdict"] = verdict(out)
    out["verdict_reason"] = verdict_reason(out, truth)
    return out
