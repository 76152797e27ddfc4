"""One seeded picking session in one process, printed as its Table II figures and the count of
every grasp outcome: the quick A/B tool behind the "picking" notes in docs/results.md.

    .venv/bin/python bench/session_outcomes.py --seed 1000 --config-text '[arm]
    grasp_depth = 0.0'

Outcomes are grasp_result_t's: SUCCESS, EMPTY, NO_CONTACT, OVERLOAD, DROPPED, REJECTED.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time

from holdsite.harness import Session
from holdsite.msg import grasp_result_t as GR

NAMES = {GR.SUCCESS: "SUCCESS", GR.EMPTY: "EMPTY", GR.NO_CONTACT: "NO_CONTACT", GR.OVERLOAD: "OVERLOAD",
         GR.DROPPED: "DROPPED", GR.REJECTED: "REJECTED"}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--parts", default="connecting_rod:20")
    p.add_argument("--config-text", default="", help="controller TOML text (overrides the defaults)")
    p.add_argument("--cell-params", default="{}", help="sim parameters as JSON, e.g. '{\"hand.max_opening\": 0.075}'")
    a = p.parse_args(argv)
    part, n = a.parts.split(":")
    t0 = time.perf_counter()
    s = Session(seed=a.seed, parts={part: int(n)}, config=a.config_text, cell_params=json.loads(a.cell_params))
    summ = s.run()
    outcomes = collections.Counter(NAMES.get(g.outcome, str(g.outcome)) for g in s.grasps)
    keys = ("p1", "within_three", "parts_removed", "parts_left", "parts_fallen", "image_cycles", "sim_seconds_per_piece")
    print(json.dumps({**{k: summ[k] for k in keys}, "outcomes": dict(outcomes), "wall_seconds": round(time.perf_counter() - t0, 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
