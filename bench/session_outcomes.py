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
from holdsite.sessions import SessionSpec, add_seed_options, run_sessions, seeds_from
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
    p.add_argument("--cell-params", default="{}", help="sim parameters as JSON, e.g. '{\"hand.max_opening\": 0.075}'")
    p.add_argument("--jobs", type=int, default=1, help="parallel sessions (default 1)")
    a = p.parse_args(argv)
    specs = [SessionSpec(seed=seed, parts=parse_parts(a.parts), config=a.config_text, cell_params=json.loads(a.cell_params),
                         extract=outcomes) for seed in seeds_from(a)]
    keys = ("p1", "within_three", "parts_removed", "parts_left", "parts_fallen", "image_cycles", "sim_seconds_per_piece")
    for summ in run_sessions(specs, jobs=a.jobs):
        if "error" in summ:
            print(json.dumps({"seed": summ["seed"], "error": summ["error"]}))
            continue
        print(json.dumps({"seed": summ["seed"], **{k: summ[k] for k in keys}, "outcomes": summ["outcomes"],
                          "fallen_by_cause": {k: n for k, n in (summ.get("parts_fallen_by_cause") or {}).items() if n},
                          "wall_seconds": round(summ["wall_seconds"], 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
