"""The vision strategy is a controller setting: the baselines run under the same executive."""

import pytest

pytest.importorskip("holdsite.sim")  # the harness runs the simulated cell
from holdsite import ConfigError  # noqa: E402
from holdsite.harness import Session, config_text  # noqa: E402


@pytest.mark.parametrize("method", ["blind", "brightest"])
def test_baseline_sessions_attempt_grasps(method):
    s = Session(seed=5, parts={"connecting_rod": 4}, config=config_text("", extra={"detector": {"method": method}}))
    for _ in range(2):
        if not s.run_cycle():
            break
    st = s.stats()
    assert st["images"] >= 1 and st["attempts"] >= 1
    kinds = {ev[2] for ev in s.trace()}
    assert {"vision_start", "vision_slice", "vision_done", "grasp_result"} <= kinds
    census = s.cell.census()
    assert sum(census.values()) == 8  # nothing lost


def test_unknown_method_is_refused():
    with pytest.raises(ConfigError, match="detector.method"):
        Session(seed=1, parts={"connecting_rod": 1}, config=config_text("", extra={"detector": {"method": "random"}}))
