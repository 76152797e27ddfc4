"""The release at the receiving site. A part held near one end hangs nearly upright from the pads,
and the MOVE down to the release pose stops when its foot meets the plate (the overload sensor).
Opened there, a rod stands on its foot and topples off the plate; so the cycle lays it down: a
push back across the closing direction at that height, then across and down to the release pose,
and only then the OPEN (Cycle::lay_path, [arm] lay_down). A part that touches only a little above
the release pose is let go where it touched, as before. Against the fake cell (fakecell.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fakecell import FakeCell, run_fake
from holdsite import _core, msg

MOVE, OPEN = msg.arm_command_t.MOVE, msg.arm_command_t.OPEN
PLATE_Z = 0.04  # the receiving plate's top in the fake, m
RELEASE_Z = 0.13  # [cell] receive_a/b's z (the default)


class HangingCell(FakeCell):
    """The fake cell whose held part hangs ``hang`` m below the TCP: a MOVE that would take its
    foot below the plate's top over a receiving site stops there with an overload, unless it was
    sent with abort_on_overload false (then the part pivots in the pads and the hand goes on)."""

    def __init__(self, bus, *, hang=0.0, **kw):
        super().__init__(bus, **kw)
        self.hang = hang
        self.log = []  # every arm command, with the TCP position it started from

    def on_command(self, c):
        start = self.pos.copy()
        self.log.append((c, start))
        target = np.array(c.position)
        if (c.kind == MOVE and self.held is not None and c.abort_on_overload and target[1] > 0.7
                and target[2] - self.hang < PLATE_Z < start[2] - self.hang):
            f = (start[2] - self.hang - PLATE_Z) / (start[2] - target[2])
            self.commands.append(c)
            self.pos = start + f * (target - start)
            self.wrist = c.wrist_rad
            self.cmd = dict(id=c.command_id, end_us=self.t + 200_000, result=msg.arm_status_t.STOP_OVERLOAD)
            return
        super().on_command(c)


def releases(cell):
    """For each OPEN over a site with a part in the hand: the motions since the descent to the
    release pose began (command, start position), the descent included."""
    out = []
    for i, (c, start) in enumerate(cell.log):
        if c.kind != OPEN or start[1] < 0.7:
            continue
        j = i
        while j > 0 and not (cell.log[j - 1][0].kind == MOVE and abs(cell.log[j - 1][0].position[2] - RELEASE_Z) < 1e-9
                             and cell.log[j - 1][0].abort_on_overload):
            j -= 1
        out.append(cell.log[j - 1:i + 1])
    return out


def run(hang, config=""):
    ctl, cell = run_fake(config, cell_class=HangingCell, hang=hang)
    assert ctl.finished
    rel = [r for r in releases(cell) if r]
    assert rel, "no part reached a receiving site"
    return ctl, cell, rel


def test_a_part_hanging_upright_is_laid_down_across_the_closing_direction_before_the_jaws_open():
    hang = 0.16  # touches 7 cm above the release pose
    ctl, cell, rel = run(hang)
    for seq in rel:
        (down, s0), *lay, (opened, at) = seq
        assert down.abort_on_overload and down.position[2] == pytest.approx(RELEASE_Z)
        touch = lay[0][1]
        h = touch[2] - RELEASE_Z
        assert h == pytest.approx(PLATE_Z + hang - RELEASE_Z, abs=1e-6)
        assert [c.kind for c, _ in lay] == [MOVE, MOVE], seq
        assert not any(c.abort_on_overload for c, _ in lay), "the lay-down pushes: the foot keeps the sensor tripped"
        w = lay[0][0].wrist_rad
        u = np.array([-math.sin(w), math.cos(w)])  # across the closing direction
        back, ahead = np.array(lay[0][0].position), np.array(lay[1][0].position)
        # Back 1.5 h at the touch's height, then down to the release height over the touch itself:
        # the part lands where it touched, over the plate's middle.
        assert back[:2] - touch[:2] == pytest.approx(-1.5 * h * u, abs=1e-9)
        assert back[2] == pytest.approx(touch[2])
        assert ahead[:2] == pytest.approx(touch[:2], abs=1e-9)
        assert ahead[2] == pytest.approx(RELEASE_Z)
        assert lay[1][0].wrist_rad == pytest.approx(w)
        # The binding bench/releases.py replays is the path the controller commanded.
        path = _core.lay_down_path(tuple(touch), w, RELEASE_Z)
        assert np.allclose(path, [back, ahead], atol=1e-12)
        assert opened.kind == OPEN and at == pytest.approx(ahead)
    # Every such part still counts as delivered: the lay-down is no drop.
    stats = [g for g in cell.grasps if g.outcome == msg.grasp_result_t.SUCCESS]
    assert len(stats) == len(rel)


def test_the_lay_down_binding_refuses_what_is_not_a_pose():
    assert _core.LAY_MIN_HEIGHT == pytest.approx(0.05)
    with pytest.raises(ValueError, match="finite"):
        _core.lay_down_path((0.1, float("nan"), 0.2), 0.0, 0.1)
    with pytest.raises(TypeError):
        _core.lay_down_path((0.1, 0.2), 0.0, 0.1)


def test_without_lay_down_or_with_a_short_hang_the_jaws_open_where_the_part_touched():
    for hang, config in ((0.16, "[arm]\nlay_down = false\n"), (0.12, "")):
        ctl, cell, rel = run(hang, config)
        for seq in rel:
            (down, _), (opened, at) = seq
            assert opened.kind == OPEN
            assert at[2] == pytest.approx(PLATE_Z + hang, abs=1e-6), (hang, config)


def test_a_part_that_hangs_clear_of_the_plate_is_released_at_the_release_pose():
    ctl, cell, rel = run(0.05)
    for seq in rel:
        (down, _), (opened, at) = seq
        assert at[2] == pytest.approx(RELEASE_Z)
