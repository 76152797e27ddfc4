"""``holdsite campaign``: the paper's picking statistics (Table II) over many seeded loads.

A *load* is one bin filled with 20 parts; a session fills both bins, so ``--loads 10`` runs 5
seeded sessions per workpiece type and vision strategy (200 parts, as in the paper). Every
session's summary is saved as ``<out>/<part>/<method>/seed_<s>.json`` as soon as it ends, so an
interrupted campaign resumes where it stopped (finished sessions are not redone). Sessions run
as Dask tasks (holdsite.sessions): on a LocalCluster of ``--jobs`` worker processes (default: the
cores), or with ``--scheduler tcp://HOST:PORT`` on a running Dask cluster (docs/cli.md).

Strategies: ``pj`` (the matched filter), and two baselines on the same seeds and the same hand:
``blind`` (random site and angle inside the bin) and ``brightest`` (brightest spot, angle from
the local gradient). The PJ method runs in the arms of ``--arms`` (ARMS), each a row of its own:
``designed`` (the controller's default: the PJ candidates rescored by the filters designed from
the part and hand models), ``clearance`` (clearance-ranked PJ, no rescoring) and ``paper`` (the
paper's plain list, ranked by M, no rescoring: examples/paper_list.toml). The baselines are never
rescored.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from . import _core
from .summary import FALL_CAUSES
from .sessions import (SessionSpec, add_seed_options, add_stop_option, build_id, exit_code, run_sessions, seeds_from, stopped, stopped_text, verdict_counts, verdict_text, add_cluster_options, cluster_from)

__all__ = ["FALL_CAUSES", "PART_TYPES", "METHODS", "ARMS", "PART_SETTINGS", "aggregate", "build_id", "session_spec", "table"]

PART_TYPES = ("connecting_rod", "yoke", "cylinder")
# Parsed in C++ (proposer.hpp); listed from there. The cup's filter ("cup") is not one of them: it is
# the vacuum hand's, chosen with the hand, and the campaign's hands are the jaws.
METHODS = tuple(m for m in _core.proposer_methods() if m != "cup")
PAPER_TABLE_II = {"p1": 0.57, "p2": 0.24, "p3": 0.06, "not_removed": 0.13}

# Per-workpiece settings, fixed before any rate is measured. Yokes and cylinders pile higher than
# the default calibration planes (the target would lie under parts); cylinders (60 mm) need the
# wide jaws (the pj-wide hand model, cell and controller alike) and a plus band of their diameter
# in pixels (60 mm / 2.81 mm per pixel ≈ 21).
# "placement" and "hand": the same without the hand and its filter's sizes, and the hand, for a
# session of another hand (--hands), which keeps the placement and drops the rest.
_HIGH = "[calibration]\nz_low = 0.18\nz_high = 0.28\n[arm]\napproach_z = 0.32\n"
PART_SETTINGS = {
    "connecting_rod": {"config": "", "cell": {}, "placement": "", "hand": "pj"},
    "yoke": {"config": _HIGH, "cell": {}, "placement": _HIGH, "hand": "pj"},
    "cylinder": {
        "config": _HIGH + 'hand = "pj-wide"\n[detector]\nW = 9\nLm = 4\nLp = 21\nD = 20.0\n',
        "cell": {"hand": "pj-wide"},
        "placement": _HIGH,
        "hand": "pj-wide",
    },
}
# --hands: the hands a campaign may run each part with (models.hpp's, and both tools on the changer).
HANDS = tuple(_core.part_models()["hands"]) + ("both",)


# The PJ method's arms: the controller configuration each adds after the user's --config.
ARMS = {
    "designed": '[rescore]\nfilter = "designed"\n',
    "clearance": '[detector]\nrank = "clearance"\n[rescore]\nfilter = "none"\n',
    "paper": '[detector]\nrank = "magnitude"\n[rescore]\nfilter = "none"\n',
}
NO_RESCORING = '[rescore]\nfilter = "none"\n'
EXTERNAL = "external"  # the method of --node: an external vision node (holdsite.node) in each session


def row_label(method: str, arm: str | None, camera: str = "intensity", hand: str | None = None) -> str:
    """The table's vision column and the folder name: the arm for PJ, the method for a baseline;
    on a depth camera followed by "-depth" (an intensity row is named as it always was); with a
    hand named (--hands) followed by "+HAND"."""
    label = arm if method == "pj" and arm else method
    label = label if camera == "intensity" else f"{label}-{camera}"
    return label if hand is None else f"{label}+{hand}"


CAMERAS = ("intensity", "depth")

# Published peers that holdsite ships as external vision nodes (docs/external.md): the method's
# node function, the node's clock, and the one camera it reads. A campaign session of such a
# method starts the node itself, on the session's own bus, as --node does.
PEERS = {
    "graspability": {"node": "holdsite.graspability:detect", "clock": "cpu", "camera": "depth"},
}


def hand_refusal(method: str, camera: str, hand: str | None) -> str | None:
    """Why a method does not run with the hand (the controller's ControllerConfig::validate says
    the same), or None: both tools run their own two filters, on intensity frames, no node."""
    if hand != "both":
        return None
    if method != "pj":
        return f"{method} with both tools (they run the jaws' and the cup's own filters)"
    if camera != "intensity":
        return "both tools read intensity frames (the cup's filter)"
    return None


def refusal(method: str, arm: str | None, camera: str) -> str | None:
    """Why the method (and PJ arm) does not run on the camera, or None when it does: the
    baselines read 8-bit intensity, so on a depth camera PJ (every arm: the designed rescoring is
    designed in height there), external nodes and the depth peers run (the controller refuses
    the others, ControllerConfig::validate); a peer runs on its own camera only."""
    if method in PEERS:
        own = PEERS[method]["camera"]
        return None if camera == own else f"{method} reads the {own} camera's frames"
    if camera == "intensity" or method in (EXTERNAL, "pj"):
        return None
    return f"{method} reads 8-bit intensity"


def applies(method: str, arm: str | None, camera: str) -> bool:
    """Whether the method (and PJ arm) runs on the camera (refusal)."""
    return refusal(method, arm, camera) is None


def default_camera(method: str) -> str:
    """The camera a method runs on when --camera is not given: a peer's own, else intensity."""
    return PEERS[method]["camera"] if method in PEERS else "intensity"


# A mixed bin takes the settings of the part in it that asks the most of the cell: the tallest
# pile sets the approach height, the widest part the hand.
_SETTINGS_ORDER = ("cylinder", "yoke", "connecting_rod")


def mix_label(mix: dict[str, int]) -> str:
    """A mixed bin's name in the table and its folder: ``mix-connecting_rod10-yoke10``."""
    return "mix-" + "-".join(f"{p}{n}" for p, n in mix.items())


def parse_mix(text: str) -> dict[str, int]:
    """``--mix connecting_rod:10,yoke:10`` (parts per bin) → the bin's counts; ValueError naming
    the option otherwise. One part type is not a mix (use --parts and --per-bin)."""
    from .sim import parse_parts

    try:
        mix = {p: n for p, n in parse_parts(text).items() if n > 0}
    except ValueError as e:
        raise ValueError(str(e).replace("--parts", "--mix", 1)) from None
    if len(mix) < 2:
        raise ValueError(f"--mix {text!r}: a mixed bin names at least two part types with a count > 0, e.g. "
                         "connecting_rod:10,yoke:10 (one type: --parts TYPE --per-bin N)")
    return mix


def settings_for(parts: dict[str, int]) -> dict:
    """The campaign's per-workpiece settings for a bin holding ``parts`` (PART_SETTINGS)."""
    return PART_SETTINGS[next(p for p in _SETTINGS_ORDER if p in parts)]


def session_spec(part: str | dict[str, int], method: str, seed: int, per_bin: int, config: str,
                 arm: str | None = None, node: str | None = None, camera: str = "intensity",
                 hand: str | None = None) -> SessionSpec:
    """One seeded session of the campaign: ``part`` (``per_bin`` of it in each bin) or a mixed
    bin's counts, its settings, ``config`` added, then the arm's configuration (PJ; ``None``: the
    controller's default) or no rescoring (a baseline). Method ``external``: ``node``
    (MODULE:FUNCTION) answers the frames, on the session's own bus; a peer (PEERS) is such a
    node too, its own function on its own clock."""
    from .harness import camera_params, config_text, with_camera, written_value

    if arm is not None and arm not in ARMS:
        raise ValueError(f"arm {arm!r}: expected one of {', '.join(ARMS)}")
    parts, name = (dict(part), mix_label(part)) if isinstance(part, dict) else ({part: per_bin}, part)
    settings = settings_for(parts)
    if hand is not None and hand not in HANDS:
        raise ValueError(f"--hands: unknown hand {hand!r}; expected some of {', '.join(HANDS)}")
    if hand is not None and hand != settings["hand"]:
        # Another hand than the part's own: its placement, the hand, and the cell given that hand.
        settings = {"config": settings["placement"] + f'[arm]\nhand = "{hand}"\n',
                    "cell": {k: v for k, v in settings["cell"].items() if k != "hand"}}
    tail = (ARMS[arm] if arm else "") if method == "pj" else NO_RESCORING
    external = method == EXTERNAL or method in PEERS
    if method in PEERS:
        node = PEERS[method]["node"]
    extra = {"vision": {"source": "external"}} if external else {"detector": {"method": method}}
    text = config_text(settings["config"] + "\n" + config + "\n" + tail, extra=extra)
    if camera != "intensity" or written_value(text, "camera", "kind") is not None:
        text = with_camera(text, camera)  # (ValueError if the configuration says another kind)
    # Sessions of another node function are not these: the saved file's name says which it was.
    label = row_label(method, arm, camera, hand)
    folder = label if method != EXTERNAL else row_label(f"{EXTERNAL}-{re.sub(r'[^A-Za-z0-9_.-]+', '_', node or '')}", None, camera, hand)
    lab = {"part": name, "method": label} | ({"node": node} if external else {})
    return SessionSpec(seed=seed, parts=parts, config=text, cell_params={**settings["cell"], **camera_params(text)}, label=lab,
                       name=f"{name}/{folder}/seed_{seed}", node=node if external else None,
                       node_clock=PEERS[method]["clock"] if method in PEERS else "wall")


def aggregate(runs: list[dict]) -> dict:
    """Pooled shares of image cycles over the sessions, with the independent-trials prediction.
    Every session counts, one that stopped early with what it did before it stopped; ``verdicts``
    counts the sessions by verdict and ``stopped`` lists the stopped ones and why."""
    cycles = sum(r["image_cycles"] for r in runs)
    r = [sum(round(x[k] * x["image_cycles"]) for x in runs) for k in ("p1", "p2", "p3", "not_removed")]
    share = [n / cycles if cycles else 0.0 for n in r]
    p1 = share[0]
    removed = sum(x["parts_removed"] for x in runs)
    sim_s = sum(x["sim_seconds"] for x in runs)
    return {
        "sessions": len(runs),
        "loads": 2 * len(runs),
        "image_cycles": cycles,
        "p1": share[0], "p2": share[1], "p3": share[2], "not_removed": share[3],
        "within_three": share[0] + share[1] + share[2],
        "p2_predicted": p1 - p1**2,
        "p3_predicted": p1 - 2 * p1**2 + p1**3,
        "attempts": sum(x["attempts"] for x in runs),
        "parts_loaded": sum(x["parts_loaded"] for x in runs),
        "parts_removed": removed,
        "parts_left": sum(x["parts_left"] or 0 for x in runs),
        # Of those, where no camera sees them (harness.leftovers; a record from before the camera
        # saw the walls has no in_view: the floor was the view). None when a session predates that record.
        "left_out_of_view": (sum(1 for x in runs for q in x.get("leftovers", ()) if not q.get("in_view", q["beyond_floor_m"] <= 0))
                             if all("leftovers" in x for x in runs if x.get("parts_left") is not None) else None),
        "parts_fallen": sum(x.get("parts_fallen") or 0 for x in runs),
        # None when a session predates the record of causes.
        "parts_fallen_by_cause": ({k: sum(x["parts_fallen_by_cause"].get(k, 0) for x in runs) for k in FALL_CAUSES}
                                  if all(x.get("parts_fallen_by_cause") is not None for x in runs) else None),
        "parts_delivered": sum(x.get("parts_delivered") or 0 for x in runs),
        "double_picks": sum(x["double_picks"] for x in runs),
        "parts_per_hour": removed / sim_s * 3600.0 if sim_s > 0 else 0.0,
        **vision_time(runs),
        "sim_seconds_per_piece": sim_s / removed if removed else None,
        "emptied": sum(1 for x in runs if (x["parts_left"] or 0) == 0),
        "wall_seconds": sum(x.get("wall_seconds", 0.0) for x in runs),
        "verdicts": verdict_counts(runs),
        "stopped": [{"seed": x["seed"], "parts_removed": x.get("parts_removed", 0), "failure": x.get("failure") or x.get("error")}
                    for x in stopped(runs)],
    }


def vision_time(runs: list[dict]) -> dict:
    """The vision's measured time per image, pooled over the sessions: for an external node
    (and a peer) the node's own measure around its function, frame by frame (``external`` in
    the session's result: what the controller charged for those frames); for a built-in method
    the vision time the controller charged on the simulated clock (its CPU model: ``ops`` by
    default), over the bin images it analysed. None when a session has no such record."""
    if runs and all("external" in r for r in runs):
        frames = sum(r["external"]["frames"] for r in runs)
        spent = sum(r["external"]["compute_seconds"] for r in runs)
        source = "node (" + "/".join(sorted({r["external"].get("clock", "wall") for r in runs})) + " clock)"
    elif runs and all("vision_seconds" in r and "images" in r for r in runs) and not any("external" in r for r in runs):
        frames = sum(r["images"] for r in runs)
        spent = sum(r["vision_seconds"] for r in runs)
        source = "controller (charged)"
    else:
        return {"vision_ms_per_image": None, "vision_time_source": None}
    return {"vision_ms_per_image": spent / frames * 1e3 if frames else None, "vision_time_source": source}


def causes_cell(by_cause: dict | None) -> str:
    """The out-of-cell causes with a count, most frequent first ("3 off_site, 1 other"), "—" for none."""
    if by_cause is None:
        return "?"
    items = sorted(((n, k) for k, n in by_cause.items() if n), key=lambda t: (-t[0], FALL_CAUSES.index(t[1])))
    return ", ".join(f"{n} {k}" for n, k in items) or "—"


def table(rows: list[dict]) -> str:
    # successes: the controller's verdict (grasp sensor at the receiving site); delivered, fallen
    # and left: the sim's census at the end. They differ when a released part sticks to a finger
    # or bounces off the site (see docs/results.md, "picking").
    # sessions: how many ended emptied / finished with parts left / stopped early (holdsite.summary);
    # a stopped session's figures are in the pooled columns, and its reason in the last column.
    head = ("| part | vision | loads | image cycles | p1 | p2 (pred.) | p3 (pred.) | not removed | within three | "
            "loaded | successes | delivered | fallen | fallen by cause | left (out of view) | double picks | parts/hour | "
            "vision ms/image | sessions emptied / finished / stopped early | stopped early |")
    lines = [head, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---|"]
    ncols = head.count("|") - 1
    for a in rows:
        if a.get("refused"):
            # A combination that does not run (campaign.refusal): its row says why, nothing measured.
            lines.append(f"| {a['part']} | {a['method']} | refused: {a['refused']} |" + " — |" * (ncols - 3))
            continue
        vt = a.get("vision_ms_per_image")
        lines.append(
            f"| {a['part']} | {a['method']} | {a['loads']} | {a['image_cycles']} | {a['p1']:.2f} | "
            f"{a['p2']:.2f} ({a['p2_predicted']:.2f}) | {a['p3']:.2f} ({a['p3_predicted']:.2f}) | {a['not_removed']:.2f} | "
            f"{a['within_three']:.2f} | {a['parts_loaded']} | {a['parts_removed']} | {a['parts_delivered']} | "
            f"{a['parts_fallen']} | {causes_cell(a.get('parts_fallen_by_cause'))} | {a['parts_left']}{'' if a.get('left_out_of_view') is None else ' (%d)' % a['left_out_of_view']} | "
            f"{a['double_picks']} | {a['parts_per_hour']:.0f} | {'?' if vt is None else f'{vt:.3g}'} | {verdict_cell(a)} |")
    t = PAPER_TABLE_II
    lines.append(f"| paper, Table II (collision fronts, connecting rods) | — | 10 | — | {t['p1']:.2f} | {t['p2']:.2f} | "
                 f"{t['p3']:.2f} | {t['not_removed']:.2f} | {t['p1'] + t['p2'] + t['p3']:.2f} | 200 | — | — | — | — | — | — | — | "
                 "— | — | — |")
    return "\n".join(lines)


def verdict_cell(a: dict) -> str:
    """The two verdict columns of an aggregate row: 'emptied / finished / stopped | reasons'."""
    v = a.get("verdicts") or {}
    counts = " / ".join(str(v.get(k, 0)) for k in ("emptied", "finished", "stopped early"))
    return f"{counts} | {stopped_text(a.get('stopped') or [], markdown=True) or '—'}"


def add_parser(sub) -> None:
    p = sub.add_parser("campaign", help="picking statistics over many seeded loads (Table II)",
                       description=__doc__.splitlines()[0])
    p.add_argument("--parts", default=None, help="workpiece types, comma-separated, a bin of one type each (default: all, "
                   "or none with --mix)")
    p.add_argument("--mix", default=None, metavar="TYPE:N,TYPE:N",
                   help="a mixed bin, parts per bin, e.g. connecting_rod:10,yoke:10: its own row (with --parts too if given)")
    p.add_argument("--methods", default=None, help="vision strategies, comma-separated (default: "
                   f"{', '.join(METHODS)}; with --node, {EXTERNAL} too): {', '.join(METHODS)}, {EXTERNAL} (--node), and "
                   "the published peers, each an external node the session starts itself: graspability (Domae et al. "
                   "2014, on the depth camera; docs/external.md)")
    p.add_argument("--node", metavar="MODULE:FUNCTION", default=None,
                   help=f"your detector as an external vision node in every session of method {EXTERNAL} "
                        "(holdsite run --node; docs/external.md)")
    p.add_argument("--arms", default=",".join(ARMS), help="the PJ method's arms, comma-separated: designed (the "
                   "default rescoring by the designed filters), clearance (clearance-ranked PJ, no rescoring), paper "
                   "(the paper's list) (default: all three)")
    p.add_argument("--camera", default=None, help="the cameras, comma-separated: intensity, depth (docs/sim.md); a row "
                   "per camera and method, those that do not run on it (on depth: the baselines; on intensity: "
                   f"{', '.join(PEERS)}) marked refused (default: each method's own camera: depth for "
                   f"{', '.join(PEERS)}, intensity for the others)")
    p.add_argument("--hands", default=None, help=f"the hands, comma-separated: {', '.join(HANDS)} (both: the pj jaws "
                   "and the vacuum cup on a tool changer, each attempt's tool chosen from their rates; docs/sim.md); a row "
                   "per hand, named METHOD+HAND (default: each part's own hand, pj-wide for cylinders, pj for the others)")
    add_seed_options(p, seed=1000, loads=10)
    p.add_argument("--per-bin", type=int, default=20, help="parts per bin load (default 20)")
    add_cluster_options(p)
    p.add_argument("--config", metavar="FILE.toml", help="controller configuration for every session")
    p.add_argument("--out", default=None, help="folder of per-session summaries (resumable; default results/campaign, "
                   "or results/campaign-STEM with --config STEM.toml, so that sessions of another configuration "
                   "are never taken for these; sessions of another build are run again)")
    p.add_argument("--json", action="store_true", help="print the aggregated rows as JSON")
    p.add_argument("--docs", default=None, help="Markdown file whose 'campaign' section is rewritten (default: "
                   "docs/results.md of the holdsite checkout holding the working directory; none outside a checkout)")
    p.add_argument("--section", default="campaign", help="name of the docs section to rewrite (default campaign)")
    p.add_argument("--no-docs", action="store_true", help="do not rewrite the docs section")
    add_stop_option(p)
    p.set_defaults(func=run)


def _list(text: str, allowed, what: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in allowed]
    if bad or not items:
        raise ValueError(f"--{what}: unknown {', '.join(bad) or '(empty)'}; expected some of {', '.join(allowed)}")
    return items


def run(args) -> int:
    mix = parse_mix(args.mix) if args.mix is not None else None
    # Every single-type bin by default; none when only a mix is asked for.
    parts: list = [] if mix and args.parts is None else _list(",".join(PART_TYPES) if args.parts is None else args.parts, PART_TYPES, "parts")
    if mix:
        parts.append(mix)
    allowed = METHODS + tuple(PEERS) + ((EXTERNAL,) if args.node else ())
    # The peers run only when named: each reads one kind of camera (PEERS) and runs a node.
    methods = _list(args.methods or ",".join(METHODS + ((EXTERNAL,) if args.node else ())), allowed, "methods")
    if args.node:
        from .node import load_function, resolve_spec

        load_function(args.node)  # a bad MODULE:FUNCTION is a usage error here, before any session
        args.node = resolve_spec(args.node)
    arms = _list(args.arms, tuple(ARMS), "arms")
    cameras = _list(args.camera, CAMERAS, "camera") if args.camera is not None else None
    # One row per camera and PJ arm, one per camera and baseline, external node or peer, where
    # the method runs on the camera: (method, arm, camera); without --camera each method on its
    # own camera (default_camera). The combinations the controller or the peer refuses are rows
    # that say so (refused).
    hands = _list(args.hands, HANDS, "hands") if args.hands is not None else [None]
    combos = [(m, a, c, h) for h in hands for c in (cameras or [None]) for m in methods for a in (arms if m == "pj" else [None])]
    combos = [(m, a, c or default_camera(m), h) for m, a, c, h in combos]
    if cameras is None:  # each camera's rows together, as with --camera
        combos.sort(key=lambda v: CAMERAS.index(v[2]))

    def why_not(m, a, c, h):
        return refusal(m, a, c) or hand_refusal(m, c, h)

    variants = [v for v in combos if why_not(*v) is None]
    refused = {v: why_not(*v) for v in combos if why_not(*v) is not None}
    if not variants:
        raise ValueError(f"--camera {args.camera}: none of the methods {', '.join(methods)} runs on it (on a depth camera: "
                         f"pj, an external node, or {', '.join(PEERS)}; on intensity all but the depth peers)")
    seeds = seeds_from(args)
    if args.per_bin < 1:
        raise ValueError(f"--per-bin must be >= 1, got {args.per_bin}")
    cluster = cluster_from(args)
    from .sim import MAX_PARTS_PER_LOAD

    if args.per_bin > MAX_PARTS_PER_LOAD:
        raise ValueError(f"--per-bin {args.per_bin}: out of range; expected 1..{MAX_PARTS_PER_LOAD} parts per bin")
    config = ""
    if args.config:
        from .config import check_config_text, read_config_text

        config = read_config_text(args.config)
        from .harness import with_camera

        check_config_text(with_camera(config, None, source=args.config), args.config)
    if args.out is None:
        args.out = f"results/campaign-{Path(args.config).stem}" if args.config else "results/campaign"
    specs = [session_spec(part, m, s, args.per_bin, config, a, args.node, c, h) for part in parts for m, a, c, h in variants
             for s in seeds]
    from .progress import Progress

    # stdout is the table's alone: the bar (a terminal only) and the line per session go to stderr.
    bar = Progress(len(specs), unit="session", desc="sessions")

    def stale(n):
        bar.line(f"holdsite campaign: {n} saved session(s) in {args.out} came from another build; running them again")

    def progress(spec, r):
        bar.line(f"{r['part']:>15} {r['method']:>9} seed {r['seed']}: {verdict_text(r)}; p1 {r['p1']:.2f}, "
                 f"within three {r['within_three']:.2f}")
        bar.update()

    try:
        results = run_sessions(specs, **cluster, out=args.out, progress=progress, on_stale=stale)
    finally:
        bar.close()
    done = {(r["part"], r["method"], r["seed"]): r for r in results}
    rows = []
    for part in parts:
        name = mix_label(part) if isinstance(part, dict) else part
        for m, arm, cam, hand in combos:
            label = row_label(m, arm, cam, hand)
            if (m, arm, cam, hand) in refused:
                rows.append({"part": name, "method": label, "refused": refused[(m, arm, cam, hand)]})
                continue
            a = aggregate([done[(name, label, s)] for s in seeds])
            a.update(part=name, method=label)
            rows.append(a)
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(table(rows))
    from .analysis.results_doc import not_in_checkout_note, results_file, write_section

    docs = results_file(args.docs, args.no_docs)
    if docs is None and not args.no_docs:
        print(not_in_checkout_note("holdsite campaign"), file=sys.stderr)
    if docs is not None:
        singles = [p for p in parts if not isinstance(p, dict)]
        sel = (f" --parts {','.join(singles)}" if singles else "") + (f" --mix {args.mix}" if mix else "")
        sel += f" --methods {','.join(methods)}"
        if "pj" in methods:
            sel += f" --arms {','.join(arms)}"
        if cameras is not None and cameras != ["intensity"]:
            sel += f" --camera {','.join(cameras)}"
        if args.hands is not None:
            sel += f" --hands {','.join(hands)}"
        # Everything that changes the figures goes into the command (--out only finds them again).
        if args.config:
            sel += f" --config {args.config}"
        if args.node:
            sel += f" --node {args.node}"
        if args.seeds is not None:
            sel += f" --seeds {','.join(map(str, seeds))}"
        elif args.seed != 1000:
            sel += f" --seed {args.seed}"
        if args.per_bin != 20 and singles:
            sel += f" --per-bin {args.per_bin}"
        loads = "" if args.seeds is not None else f" --loads {args.loads}"
        names = [mix_label(p) if isinstance(p, dict) else p for p in parts]
        body = (f"## Picking statistics (Table II): {', '.join(names)}\n\nRegenerate: `holdsite campaign{sel}{loads}"
                f"{'' if args.section == 'campaign' else ' --section ' + args.section}` "
                f"(seeds {seeds[0]}..{seeds[-1]}, {args.per_bin} parts per bin, both cores; resumable).\n\n" + table(rows))
        write_section(docs, args.section, body)
    return exit_code(results, args.allow_stopped, command="holdsite campaign")
