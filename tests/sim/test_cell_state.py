"""The cell's state (Cell.save_state / restore_state, what holdsite-sim --checkpoint writes): a cell
restored from it reports what the saved one reported and then steps exactly as it does, through a
grasp; bad state is refused naming its source; holdsite-sim's --checkpoint options are checked.
The restart of a killed holdsite-sim from its checkpoint, on processes: tests/faults/test_cell_faults.py."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

pytest.importorskip("holdsite.sim")
from holdsite.executables import exe  # noqa: E402
from holdsite.sim import Cell  # noqa: E402

SEED = 7


def same(a: Cell, b: Cell) -> bool:
    return (a.parts() == b.parts() and a.status() == b.status() and a.census() == b.census() and a.time == b.time
            and np.array_equal(a.render("A")[0], b.render("A")[0]))


def grasp_steps(cell: Cell, part: dict):
    """A pick of `part` as the controller makes it, one command at a time (each a callable)."""
    x, y, _ = part["feature_centre"]
    ax = part["feature_axis"]
    wrist = float(np.arctan2(ax[1], ax[0]) + np.pi / 2)
    wrist = (wrist + np.pi / 2) % np.pi - np.pi / 2
    return [lambda c: c.move_to(x, y, 0.20, wrist), lambda c: c.open(0.03), lambda c: c.guarded_move_down(0.18, 0.05),
            lambda c: c.move_to(x, y, max(0.016, c.status()["z"] - 0.015), wrist), lambda c: c.close(20.0), lambda c: c.move_to(x, y, 0.25, wrist), lambda c: c.move_to(0.35, 0.78, 0.25, wrist)]


def step_and_compare(a, steps, save_after, fresh):
    """Runs the commands `steps` on cell `a`; after `save_after` of them a `fresh()` cell restores
    `a`'s state and runs the rest beside it, compared at every 50 ms (hand on the part, lift, carry)."""
    b = None
    for i, command in enumerate(steps):
        if i == save_after:
            b = fresh()
            assert b.restore_state(a.save_state(), "the saved cell") == 0
            assert same(a, b)
        for c in (a, b) if b is not None else (a,):
            r = command(c)
            assert r.accepted, r.reason
        for _ in range(100):
            for c in (a, b) if b is not None else (a,):
                c.advance(0.05)
            if b is not None:
                assert a.parts() == b.parts() and a.status() == b.status()
            if all(a.status()[ch]["state"] != "running" for ch in ("arm", "gripper")):
                break
    assert same(a, b)


@pytest.mark.parametrize("save_after", [0, 3, 4, 5])
def test_a_restored_cell_steps_exactly_as_the_saved_one_through_a_grasp(save_after):
    a = Cell(seed=SEED, parts={"connecting_rod": 4})
    target = next(p for p in a.parts() if p["location"] == "bin_A")
    steps = grasp_steps(a, target)
    step_and_compare(a, steps, save_after, lambda: Cell(seed=SEED))  # loads nothing: the state brings the parts
    # The pick held the part over the site, so the comparison went through contact and a carry.
    assert a.status()["grasp"] and a.parts()[target["id"]]["location"] == "hand", (a.status(), a.parts()[target["id"]])


def _commands(cell: Cell, commands) -> None:
    for command in commands:
        r = command(cell)
        assert r.accepted, r.reason
        assert cell.wait(15.0)


def _census_is_the_records(c: Cell) -> None:
    # The census counts the parts out of the world as they leave (a restored cell from its records):
    # the same as counting every part's record.
    records = c.parts()
    locations, causes = {}, {}
    for r in records:
        locations[r["location"]] = locations.get(r["location"], 0) + 1
        if r["fall_cause"] is not None:
            causes[r["fall_cause"]] = causes.get(r["fall_cause"], 0) + 1
    assert {k: v for k, v in c.census().items() if v} == locations
    assert {k: v for k, v in c.fallen_by_cause().items() if v} == causes
    assert c.parts_in_hand() == [r["id"] for r in records if r["location"] == "hand"]


def test_parts_gone_for_good_leave_the_world_and_a_restored_cell_steps_on_exactly():
    # A part delivered (the site's conveyor takes it) and one dropped on the cell floor leave the
    # physics world; their records stay. A cell restored from that state has them as records only,
    # and steps on exactly as the saved one through the next grasp.
    a = Cell(seed=SEED, parts={"connecting_rod": 4})
    n = a.parts_in_world
    gone = []
    for dest in ((0.35, 0.78), (0.60, 0.85)):  # over site 1; over the floor between the sites
        target = next(p for p in a.parts() if p["location"] == "bin_A")
        _commands(a, grasp_steps(a, target)[:-1] + [lambda c, d=dest: c.move_to(d[0], d[1], 0.25, c.status()["wrist"]),
                                                    lambda c: c.open(0.03)])
        a.advance(3.0)  # at rest by now
        gone.append(target["id"])
    delivered, fallen = (a.parts()[i] for i in gone)
    assert delivered["location"] == "site_1" and delivered["position"][2] < -5 and not delivered["awake"]
    assert fallen["location"] == "out" and fallen["fall_cause"] is not None and 0 < fallen["position"][2] < 0.05, fallen
    assert a.parts_in_world == n - 2 and a.census()["site_1"] == 1 and a.census()["out"] == 1
    assert a.parts()[gone[1]] == fallen  # a record: nothing about it changes any more
    b = Cell(seed=SEED)
    assert b.restore_state(a.save_state(), "the saved cell") == 0
    assert same(a, b) and b.parts_in_world == a.parts_in_world
    for c in (a, b):
        _census_is_the_records(c)
    target = next(p for p in a.parts() if p["location"] == "bin_A")
    for command in grasp_steps(a, target):
        for c in (a, b):
            r = command(c)
            assert r.accepted, r.reason
        for _ in range(100):  # 50 ms at a time, compared all the way
            for c in (a, b):
                c.advance(0.05)
            assert a.parts() == b.parts() and a.status() == b.status()
            if all(a.status()[ch]["state"] != "running" for ch in ("arm", "gripper")):
                break
    assert same(a, b) and a.parts()[target["id"]]["location"] == "hand"
    for c in (a, b):
        _census_is_the_records(c)  # with a part in the hand


def test_bad_state_is_refused_naming_its_source():
    a = Cell(seed=SEED, parts={"connecting_rod": 2})
    state = a.save_state()
    for cell, data, says in ((Cell(seed=SEED + 1), state, "--seed"), (Cell(seed=SEED, parts={"connecting_rod": 1}), state, "loaded parts"),
                             (Cell(seed=SEED), state[:-40], "cut short"), (Cell(seed=SEED), b"garbage" + state, "not a holdsite-sim state"),
                             (Cell(seed=SEED), state[:-4] + b"end\nXX", "cut short")):
        with pytest.raises(ValueError) as e:
            cell.restore_state(data, "cell.checkpoint")
        assert "cell.checkpoint" in str(e.value) and says in str(e.value), str(e.value)


def _sim(*args, timeout=30):
    return subprocess.run([exe("holdsite-sim"), "--lcm-url", "memq://", "--parts", "connecting_rod:1", *args],
                          capture_output=True, text=True, timeout=timeout)


def test_holdsite_sim_checkpoint_options_are_checked(tmp_path):
    r = _sim("--checkpoint", str(tmp_path / "c"))
    assert r.returncode == 2 and "--checkpoint needs --journal" in r.stderr, r.stderr
    r = _sim("--journal", str(tmp_path / "j"), "--checkpoint", str(tmp_path / "c"), "--checkpoint-every", "0")
    assert r.returncode == 2 and "--checkpoint-every" in r.stderr, r.stderr
    bad = tmp_path / "bad.checkpoint"
    bad.write_bytes(b"holdsite-sim-checkpoint 2\n" + b"\0" * 12)
    (tmp_path / "j").write_bytes(b"")
    r = _sim("--journal", str(tmp_path / "j"), "--checkpoint", str(bad), "--resume")
    assert r.returncode == 2 and f"--checkpoint {bad}" in r.stderr and "cut short" in r.stderr, r.stderr
    bad.write_bytes(b"holdsite-sim-checkpoint 1\n" + b"\0" * 12)  # without the served frames
    r = _sim("--journal", str(tmp_path / "j"), "--checkpoint", str(bad), "--resume")
    assert r.returncode == 2 and "written by an older holdsite-sim" in r.stderr, r.stderr


def test_a_restored_sim_answers_a_repeated_request_with_the_frame_the_dead_one_served(tmp_path):
    """A frame served in the round of the last GRANT may not have reached the controller (its
    datagram lost), which then asks again; the checkpoint holds it, so the restored sim answers
    with the same bytes instead of nothing (and the controller need not count it missing)."""
    from holdsite import _core, msg

    def request(bus, rid):
        q = msg.camera_request_t()
        q.request_id, q.bin, q.kind = rid, 0, msg.image_t.KIND_BIN
        bus.publish(msg.CAMERA_REQUEST, q.encode())
        bus.drain()
        return [d for ch, d in bus.take() if ch == msg.CAMERA[0]]

    def grant(bus, seq, rid):
        g = msg.clock_t()
        g.kind, g.sequence, g.until_utime, g.request_id = msg.clock_t.GRANT, seq, 1000 * seq, rid
        bus.publish(msg.CLOCK, g.encode())
        bus.drain()
        bus.take()

    cell, bus = Cell(seed=SEED, parts={"connecting_rod": 2}), _core.Bus("memq://")
    server = _core.CellServer(bus, cell._c)
    cp = tmp_path / "cell.checkpoint"
    server.set_checkpoint(str(cp))
    server.start()
    bus.drain()
    first = request(bus, 1)
    grant(bus, 1, 1)  # answers TICK 0, which carried no request: frame 1 may be lost yet, and is kept
    second = request(bus, 2)
    grant(bus, 2, 2)  # answers TICK 1, which carried request 1: the controller had frame 1; frame 2 is kept
    assert len(first) == len(second) == 1 and server.checkpoints == 2
    restored, bus2 = Cell(seed=SEED), _core.Bus("memq://")
    server2 = _core.CellServer(bus2, restored._c)
    assert server2.restore_checkpoint(str(cp))
    assert request(bus2, 2) == second  # the same bytes, not a new exposure
    assert request(bus2, 1) == []      # confirmed before the checkpoint: not kept
    assert request(bus2, 3) != []      # and the next request is a new frame


def cup_steps(part: dict):
    """A pick of `part` with the vacuum cup, one command at a time: down on its top until the
    proximity trips, 4 mm further, suction on, lift, carry."""
    x, y, _ = part["feature_centre"]

    def press(c):
        s = c.status()
        return c.move_to(s["x"], s["y"], s["z"] - 0.004, 0.0)

    return [lambda c: c.move_to(x, y, 0.25, 0.0), lambda c: c.guarded_move_down(0.22, 0.05), press, lambda c: c.close(),
            lambda c: c.move_to(x, y, 0.25, 0.0), lambda c: c.move_to(0.35, 0.78, 0.25, 0.0)]


@pytest.mark.parametrize("save_after", [1, 3, 4, 5])
def test_a_restored_vacuum_cell_steps_exactly_as_the_saved_one_through_a_pick(save_after):
    """The cup's state (suction, the seal, its part, the lip's gaps, the bellows) comes back too:
    saved before the seal, at it (suction on, sealing), lifting and carrying under vacuum."""
    params = {"hand": "vacuum"}
    a = Cell(seed=3, parts=None, params=params)
    a.load("A", {"cylinder": 2})
    target = max((p for p in a.parts() if p["location"] == "bin_A"), key=lambda p: p["feature_centre"][2])  # the top one
    step_and_compare(a, cup_steps(target), save_after, lambda: Cell(seed=3, params=params))
    assert a.status()["vacuum"] and a.parts()[target["id"]]["location"] == "hand", (a.status(), a.parts()[target["id"]])


def test_a_state_is_refused_by_a_cell_with_another_hand_and_older_states_are_refused():
    a = Cell(seed=SEED, parts={"connecting_rod": 2})
    state = a.save_state()
    for hand in ("vacuum", "pj-wide"):
        with pytest.raises(ValueError, match=f"cell.checkpoint: written for --hand pj, this cell has --hand {hand}"):
            Cell(seed=SEED, params={"hand": hand}).restore_state(state, "cell.checkpoint")
    # States 1 (before the hands) and 2 (before parts that left were taken out of the world).
    magic, name = b"holdsite-sim-state 3\n", b"\x02\x00\x00\x00pj"
    at = len(magic) + 8
    assert state.startswith(magic) and state[at:at + len(name)] == name
    for version in (1, 2):
        old = b"holdsite-sim-state %d\n" % version + state[len(magic):]
        with pytest.raises(ValueError, match="old.checkpoint: .*expected 'holdsite-sim-state 3' first"):
            Cell(seed=SEED).restore_state(old, "old.checkpoint")


def test_a_pile_can_be_drawn_again_and_same_pile_needs_reload():
    """holdsite-sim --reload --same-pile (the soak) drops the first load's piles again: pile 1 is
    what bin A's first load drew, and another pile number draws another pile."""
    poses = lambda c: [p["position"] for p in c.parts()]  # noqa: E731
    first = Cell(seed=8)
    first.load("A", {"connecting_rod": 3})
    again = Cell(seed=8)
    again.load("A", {"connecting_rod": 3}, pile=1)
    other = Cell(seed=8)
    other.load("A", {"connecting_rod": 3}, pile=3)
    assert poses(again) == poses(first)
    assert poses(other) != poses(first)
    for bad in (-1, 1.5, "1", True):
        with pytest.raises(ValueError, match="pile"):
            again.load("A", {"connecting_rod": 1}, pile=bad)
    r = _sim("--same-pile")
    assert r.returncode == 2 and "--same-pile: only with --reload" in r.stderr, r.stderr


def test_the_physics_work_counts_what_the_steps_did():
    """Cell.work() (bench/bench_soak.py sets the sim's CPU beside it): a settling pile makes contacts with
    parts awake; a pile asleep costs steps and nothing else; the counts do not go back to the simulation."""
    c = Cell(seed=SEED)
    assert c.work() == {"steps": 0, "contact_joints": 0, "awake_part_steps": 0}
    c.load("A", {"connecting_rod": 4})
    settled = c.work()
    assert settled["steps"] > 100 and settled["contact_joints"] > settled["steps"] and settled["awake_part_steps"] > 0
    assert settled["awake_part_steps"] <= 4 * settled["steps"]
    c.advance(0.5)  # the settled load was put to sleep: nothing awake touches anything
    asleep = c.work()
    assert asleep["steps"] == settled["steps"] + 500
    assert (asleep["contact_joints"], asleep["awake_part_steps"]) == (settled["contact_joints"], settled["awake_part_steps"])
    # A restored cell steps on exactly; its work counts from the restore, the clock's steps with it.
    d = Cell(seed=SEED)
    d.restore_state(c.save_state(), "cell.checkpoint")
    assert d.work() == {"steps": asleep["steps"], "contact_joints": 0, "awake_part_steps": 0}
