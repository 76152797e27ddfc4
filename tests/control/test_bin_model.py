"""The bin model (bin_model.hpp): with the cameras over the whole bin opening, the bare floor lies
between darker walls and the PJ filter peaks along the floor's edges. Near the walls a peak must
stand above both jaw bands by T, so an empty cell is empty at its first images."""

import pytest

pytest.importorskip("holdsite.sim")  # the harness runs the simulated cell
from holdsite.harness import Session, config_text  # noqa: E402


def test_an_empty_cell_is_empty_at_once():
    s = Session(seed=1000, parts={})
    r = s.run()
    assert r["verdict"] == "emptied" and r["attempts"] == 0 and r["image_cycles"] == 0


def test_without_the_wall_band_the_floors_edges_are_tried():
    # The cause, shown: the floor's step to a wall alone passes T, and grasps are aimed at it.
    s = Session(seed=1000, parts={}, config=config_text("", extra={"cell": {"wall_band": False}}))
    for _ in range(6):
        if s.stats()["attempts"] >= 1 or not s.run_cycle():
            break
    assert s.stats()["attempts"] >= 1
