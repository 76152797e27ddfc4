"""Seeded picking sessions, each printed as its Table II figures and the count of every grasp
outcome: the quick A/B tool behind the "picking" notes in docs/results.md. Seeds as everywhere:
--seed S --loads N (N/2 two-bin sessions; default one) or --seeds S,S,...

    .venv/bin/python bench/session_outcomes.py --seed 1000 --config-text '[arm]
    grasp_depth = 0.0'

Outcomes are grasp_result_t's: SUCCESS, EMPTY, NO_CONTACT, OVERLOAD, DROPPED, REJECTED.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys

from holdsite.msg import grasp_result_t as GR
from holdsite.sessions import (SessionSpec, add_seed_options, add_stop_option, exit_code, run_sessions, seeds_from, add_cluster_options, cluster_from)
from holdsite.harness import camera_of, camera_params, config_text, with_camera
from holdsite.sim import parse_parts

NAMES = {GR.SUCCESS: "SUCCESS", GR.EMPTY: "EMPTY", GR.NO_CONTACT: "NO_CONTACT", GR.OVERLOAD: "OVERLOAD",
         GR.DROPPED: "DROPPED", GR.REJECTED: "REJECTED"}


def outcomes(session) -> dict:
    return {"outcomes": dict(collections.Counter(NAMES.get(g.outcome, str(g.outcome)) for g in session.grasps))}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_seed_options(p, seed=1000, loads=2)
    p.add_argument("--parts", default="connecting_rod:20")
    p.add_argument("--config-text", default="", help="controller TOML text (overrides the defaults)")
    p.add_argument("--cell-params", default="{}", help="sim parameters as JSON, e.g. '{\"hand\": \"pj-wide\"}'")
    p.add_argument("--camera", choices=("intensity", "depth"), default=None, help="the cell's and the controller's camera")
    p.add_argument("--node", metavar="MODULE:FUNCTION", default=None,
                   help="an external vision node in every session ([vision] source = external; docs/external.md)")
    p.add_argument("--node-params", default="{}", metavar="JSON",
                   help="keyword arguments for the node's function, e.g. '{\"insertion_mm\": 6}' (holdsite.graspability)")
    p.add_argument("--node-clock", choices=("wall", "cpu"), default="wall", help="what the node charges (default wall)")
    add_cluster_options(p, jobs=1)  # one worker: wall times undisturbed
    add_stop_option(p)
    a = p.parse_args(argv)
    config, cell = a.config_text, json.loads(a.cell_params)
    if a.node:
        config = config_text(config, extra={"vision": {"source": "external"}})
    if a.camera or camera_of(config) != "intensity":
        config = with_camera(config, a.camera)
        cell = {**cell, **camera_params(config)}
    specs = [SessionSpec(seed=seed, parts=parse_parts(a.parts), config=config, cell_params=cell, extract=outcomes, node=a.node,
                         node_clock=a.node_clock, node_params=json.loads(a.node_params)) for seed in seeds_from(a)]
    keys = ("verdict", "p1", "within_three", "parts_removed", "parts_left", "parts_fallen", "image_cycles",
            "sim_seconds_per_piece", "vision_seconds", "images", "verdict_reason")
    results = run_sessions(specs, **cluster_from(a))
    for summ in results:
        # A session that stopped early is printed with what it did (its verdict_reason says why).
        print(json.dumps({"seed": summ["seed"], **{k: summ.get(k) for k in keys}, "outcomes": summ.get("outcomes", {}),
                          "fallen_by_cause": {k: n for k, n in (summ.get("parts_fallen_by_cause") or {}).items() if n},
                          "wall_seconds": round(summ.get("wall_seconds") or 0.0, 1),
                          **({"node_ms_per_frame": round(summ["external"]["compute_seconds"] / summ["external"]["frames"] * 1e3, 2)}
                             if summ.get("external", {}).get("frames") else {})}))
    return exit_code(results, a.allow_stopped, command="session_outcomes.py")


if __name__ == "__main__":
    sys.exit(main())
