"""A hand that cannot move is not a holdsite that keeps failing: the cycle backs off from a stuck
approach (HOME, a new image, the other bin) and ends the session only when the robot does not
move whatever it is told; a false holdsite the hand reaches and fails on again and again is
retired by the failure memory, never taken for a stuck robot. Against the fake cell
(fakecell.py)."""

from __future__ import annotations

import numpy as np

from fakecell import FakeCell, run_fake
from holdsite import msg

MOVE, GUARDED = msg.arm_command_t.MOVE, msg.arm_command_t.GUARDED_MOVE
HOME = (0.6, 0.66, 0.4)  # [cell] home


class Cell(FakeCell):
    """The fake cell with two faults. ``jam``: (bin, index) of a part whose every descent ends in
    an overload 4 cm above it (a part wedged under a wall lip: the hand travels, then hits).
    ``wedged(cell, command)``: True while the arm is blocked: a MOVE or GUARDED_MOVE then stops
    at once where the hand is (STOP_BLOCKED / STOP_OVERLOAD, no travel)."""

    def __init__(self, bus, *, jam=None, wedged=None, **kw):
        super().__init__(bus, **kw)
        self.jam = None if jam is None else [p for p in self.parts if p["bin"] == jam[0]][jam[1]]
        self.wedged = wedged
        self.jam_hits = 0
        self.log = []  # ("cmd", command, blocked) and ("grasp", result), in the order they came
        log = self.log

        class Grasps(list):
            def append(self, g):
                log.append(("grasp", g, None))
                super().append(g)

        self.grasps = Grasps()

    def on_command(self, c):
        blocked = c.kind in (MOVE, GUARDED) and self.wedged is not None and self.wedged(self, c)
        self.log.append(("cmd", c, blocked))
        if blocked:
            self.commands.append(c)
            result = msg.arm_status_t.STOP_BLOCKED if c.kind == MOVE else msg.arm_status_t.STOP_OVERLOAD
            self.cmd = dict(id=c.command_id, end_us=self.t + 50_000, result=result)
            return
        if c.kind == GUARDED and self.jam is not None and self.jam["where"] == "bin":
            d = np.array(c.direction)
            t = (self.jam["top"] + 0.04 - self.pos[2]) / d[2]
            q = self.pos + t * d
            if 0 <= t <= c.max_distance and np.hypot(q[0] - self.jam["x"], q[1] - self.jam["y"]) < 0.03:
                self.commands.append(c)
                self.jam_hits += 1
                self.pos = q
                self.cmd = dict(id=c.command_id, end_us=self.t + int(t / c.max_speed * 1e6) // 1000 * 1000 + 1000,
                                result=msg.arm_status_t.STOP_OVERLOAD)
                return
        super().on_command(c)


def backed_off(cell) -> int:
    """Checks that every attempt whose motions were all blocked (a stuck attempt) was followed by
    a move HOME, not by the next holdsite's approach; returns how many there were."""
    n, motions = 0, []
    for i, (kind, m, blocked) in enumerate(cell.log):
        if kind == "cmd" and m.kind in (MOVE, GUARDED):
            motions.append(blocked)
        elif kind == "grasp":
            if motions and all(motions):
                nxt = next((c for k, c, _ in cell.log[i + 1:] if k == "cmd" and c.kind in (MOVE, GUARDED)), None)
                assert nxt is None or (nxt.kind == MOVE and np.allclose(nxt.position, HOME)), (i, nxt)
                n += 1
            motions = []
    return n


def run(config="", **kw):
    return run_fake(config, cell_class=Cell, **kw)


def test_a_false_holdsite_that_fails_again_and_again_is_retired_not_called_stuck():
    # Up to eight failures before the memory retires the site: each time the hand travels down
    # and lifts back to the same approach point, which is not a robot that cannot move.
    ctl, cell = run("[memory]\nmax_failures = 8\nimages = 1\n", seed=3, parts_per_bin=3, jam=(1, 0))
    st = ctl.stats()
    assert st["failure"] == "", st["failure"]
    assert st["finished"] and st["bin_empty"] == (True, True)
    # Past the old "six failures that leave the hand where it was" limit, and bounded: the 8 cm bar
    # (28 px) offers at most four holdsites D = 10 px apart, each retired after its eighth failure.
    assert 6 < cell.jam_hits <= 4 * 8
    assert cell.jam["where"] == "bin"  # it is still there: the bin is declared empty, with it in it
    assert sum(p["where"] == "site" for p in cell.parts) == st["parts_removed"] == 5
    # With the default memory (n = 2) it is retired at once.
    ctl, cell = run("", seed=3, parts_per_bin=3, jam=(1, 0))
    assert ctl.stats()["failure"] == "" and cell.jam_hits <= 4 * 2


def test_a_stuck_approach_backs_off_reimages_and_works_the_other_bin():
    # The arm is blocked while it is over bin A for the first 20 s of the session; it recovers.
    t_end = {}

    def wedged(cell, c):
        # From the first grasp's descent on: the calibration tour before it (the hand holding the
        # target over each bin) is not what this test wedges.
        if "t" not in t_end:
            if c.kind != GUARDED:
                return False
            t_end["t"] = cell.t + 20_000_000
        return cell.t < t_end["t"] and cell.pos[0] < 0.55 and c.position[0] < 0.55 and cell.pos[2] < 0.39

    ctl, cell = run("", seed=3, parts_per_bin=3, wedged=wedged)
    st = ctl.stats()
    assert st["failure"] == "" and st["finished"] and st["bin_empty"] == (True, True)
    assert sum(p["where"] == "site" for p in cell.parts) == st["parts_removed"] == 6
    stuck = backed_off(cell)
    assert stuck >= 1, "the fault never hit an attempt: the test did not test anything"


def test_a_robot_that_never_moves_ends_the_session_as_stuck():
    # From the first attempt on, no motion moves the hand: six stuck attempts, each followed by a
    # back-off that does not move it either, then the session stops and says so.
    started = {}

    def wedged(cell, c):
        if c.kind == GUARDED:
            started["yes"] = True
        return "yes" in started

    ctl, cell = run("", seed=3, parts_per_bin=3, wedged=wedged)
    st = ctl.stats()
    assert "the robot is stuck" in st["failure"] and not st["finished"]
    assert st["attempts"] <= 7
    assert backed_off(cell) >= 5  # it backed off after each stuck attempt
