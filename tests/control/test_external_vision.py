"""Any detector in the cell ([vision] source = "external", #18 item 2): a node on the bus answers
each bin frame; the controller holds the clock for the answer within a wall-clock budget, charges
the node's measured time, masks the sites with its failure memory, and survives nodes that
answer late, never, with garbage or with sites outside the image."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytest.importorskip("holdsite.sim")  # the harness runs the simulated cell
import holdsite  # noqa: E402
from holdsite import ConfigError, msg  # noqa: E402
from holdsite.harness import Session, config_text  # noqa: E402

PARTS = {"connecting_rod": 3}


def external(budget: float | None = None) -> str:
    kv = {"source": "external"}
    if budget is not None:
        kv["external_budget_seconds"] = budget
    return config_text("", extra={"vision": kv})


def pj(image):
    """The project's own PJ filter, called from Python: a detector the cell is known to empty bins with."""
    return [(h.cx, h.cy, h.angle_deg, h.magnitude) for h in holdsite.detect(image)]


class Recorder:
    """Wraps a node and keeps every answer it sends, decoded."""

    def __init__(self, node):
        self.node, self.answers = node, []

    def handle(self, ch, data):
        out = self.node.handle(ch, data)
        self.answers += [msg.ext_vision_t.decode(d) for _, d in out]
        return out


def run(session: Session, wall_limit: float = 120.0) -> dict:
    t0 = time.monotonic()

    def poll(s):
        assert time.monotonic() - t0 < wall_limit, "the session hung"

    return session.run(poll=poll)


def test_a_python_node_empties_the_bins_and_its_measured_time_is_charged():
    rec = Recorder(holdsite.vision_node(pj, name="pj-in-python"))
    s = Session(seed=1, parts=PARTS, config=external(), nodes=[rec])
    out = run(s)
    assert out["verdict"] == "emptied" and out["parts_left"] == 0, out
    assert out["parts_removed"] >= 1
    # Each analysed frame is charged exactly the time its answer carried (µs, rounded down).
    answered = {(a.bin, a.image_index): a.compute_seconds for a in rec.answers}
    lists = s.vision["A"] + s.vision["B"]
    assert lists and len(answered) == rec.node.frames
    for lst in lists:
        c = answered[(lst.bin, lst.image_index)]
        assert c - 1e-6 <= lst.analysis_seconds <= c + 1e-9, (lst.analysis_seconds, c)
    assert s.controller.vision_seconds == pytest.approx(sum(lst.analysis_seconds for lst in lists), abs=1e-6)
    st = s.controller.external_stats()
    assert st["answers"] == rec.node.frames and st["skipped"] == 0 and st["node"] == "pj-in-python"
    assert s.controller.bad_frames == 0 and s.controller.ignored_messages == 0


def test_a_slow_node_costs_simulated_time():
    def slow(image):
        time.sleep(0.05)
        return pj(image)

    s = Session(seed=1, parts={"connecting_rod": 1}, config=external(), nodes=[holdsite.vision_node(slow)])
    for _ in range(2):
        s.run_cycle()
    lists = s.vision["A"] + s.vision["B"]
    assert lists and all(lst.analysis_seconds >= 0.05 for lst in lists)
    trace = s.trace()
    starts = {(e[3], e[4]): e[0] for e in trace if e[2] == "vision_start"}
    # The analysis finishes its measured time after it started, on the simulated clock, charged
    # in quanta of [executive] max_slice_seconds (10 ms) that add up to the whole.
    for lst in lists:
        t0 = starts[(lst.bin, lst.image_index)]
        assert lst.utime - t0 >= 50_000
        quanta = [e[4] for e in trace if e[2] == "vision_slice" and e[3] == lst.bin and t0 <= e[0] < lst.utime]
        assert len(quanta) >= 5 and max(quanta) <= 10_000
        assert sum(quanta) == pytest.approx(lst.analysis_seconds * 1e6, abs=1)


def test_a_node_that_never_answers_skips_frames_and_stops_the_session_clearly():
    class Silent:
        def handle(self, ch, data):
            return []

    s = Session(seed=1, parts=PARTS, config=external(budget=0.05), nodes=[Silent()])
    t0 = time.monotonic()
    out = run(s, wall_limit=30)
    assert time.monotonic() - t0 < 30
    assert out["verdict"] != "emptied"
    assert "external vision: 4 frames of bin" in out["failure"] and "without a usable answer" in out["failure"], out["failure"]
    skipped = s.controller.external_stats()["skipped"]
    assert 4 <= skipped <= 8  # 4 in a row of one bin; the other bin's frames are skipped meanwhile
    assert s.controller.bad_frames == skipped  # skipped frames are counted with the bad ones (HOLDSITE_STATS)
    assert any("no usable answer to frame" in n and "frame skipped" in n for n in s.controller.notices)


def test_the_same_without_any_node():
    s = Session(seed=1, parts={"connecting_rod": 1}, config=external(budget=0.05))
    out = run(s, wall_limit=30)
    assert "without a usable answer" in out["failure"]


def test_a_late_answer_skips_its_frame_and_the_session_goes_on():
    calls = []

    def late_once(image):
        calls.append(1)
        if len(calls) == 1:
            time.sleep(0.3)
        return pj(image)

    s = Session(seed=1, parts=PARTS, config=external(budget=0.2), nodes=[holdsite.vision_node(late_once)])
    out = run(s)
    assert out["verdict"] == "emptied", out
    st = s.controller.external_stats()
    # Both bins are imaged at the start: the other bin's frame waited behind the slow one, and is
    # late too when it came in the same batch.
    assert st["skipped"] in (1, 2) and s.controller.bad_frames == st["skipped"]
    assert s.controller.ignored_messages >= 1  # the late answer itself
    assert any("past the budget" in n or "no usable answer" in n for n in s.controller.notices)


def test_a_node_always_late_stops_the_session():
    def late(image):
        time.sleep(0.12)
        return []

    s = Session(seed=1, parts=PARTS, config=external(budget=0.1), nodes=[holdsite.vision_node(late)])
    out = run(s, wall_limit=30)
    assert "without a usable answer" in out["failure"]


class Garbage:
    """Sends damaged and inconsistent answers before (optionally) the good one."""

    def __init__(self, good=None):
        self.good = good
        self.rng = np.random.default_rng(0)

    def handle(self, ch, data):
        if ch not in msg.CAMERA:
            return []
        im = msg.image_t.decode(data)
        if im.kind != msg.image_t.KIND_BIN:
            return []
        out = msg.EXT_VISION[im.bin]
        bad = [self.rng.integers(0, 256, 40, dtype=np.uint8).tobytes(), b"", b"\x00" * 7]
        for change in ({"request_id": im.request_id + 1000}, {"bin": 1 - im.bin}, {"compute_seconds": -1.0},
                       {"compute_seconds": math.nan}, {"image_index": im.image_index + 5}, {"request_id": -3}):
            r = msg.ext_vision_t()
            r.request_id, r.bin, r.image_index, r.compute_seconds = im.request_id, im.bin, im.image_index, 0.001
            for k, v in change.items():
                setattr(r, k, v)
            bad.append(r.encode())
        full = msg.ext_vision_t()
        full.request_id, full.bin, full.image_index = im.request_id, im.bin, im.image_index
        bad.append(full.encode()[:-3] if len(full.encode()) > 3 else b"")  # truncated
        replies = [(out, b) for b in bad]
        if self.good is not None:
            replies += self.good.handle(ch, data)
        return replies


def test_garbage_answers_are_ignored_and_counted():
    s = Session(seed=1, parts=PARTS, config=external(), nodes=[Garbage(good=holdsite.vision_node(pj))])
    out = run(s)
    assert out["verdict"] == "emptied", out
    assert s.controller.ignored_messages >= 8
    assert s.controller.external_stats()["skipped"] == 0


def test_only_garbage_stops_the_session_clearly():
    s = Session(seed=1, parts=PARTS, config=external(budget=0.05), nodes=[Garbage()])
    out = run(s, wall_limit=30)
    assert "without a usable answer" in out["failure"]
    assert s.controller.ignored_messages >= 8 * 4


def test_sites_outside_the_image_are_dropped():
    def with_strays(image):
        h, w = image.shape
        return [(-5, 10, 0, 1e9), (w + 3, 10, 0, 1e9), (10, h, 0, 1e9), (math.nan, 3, 0, 1e9), (5, 5, math.inf, 1e9)] + pj(image)

    s = Session(seed=1, parts=PARTS, config=external(), nodes=[holdsite.vision_node(with_strays)])
    out = run(s)
    assert out["verdict"] == "emptied", out
    st = s.controller.external_stats()
    assert st["dropped_sites"] == 5 * st["answers"]
    assert any("5 of" in n and "outside the 172 x 172 image or not finite, dropped" in n for n in s.controller.notices)
    for g in s.grasps:
        assert 0 <= g.x_px <= 171 and 0 <= g.y_px <= 171


def test_a_failing_function_skips_the_frame_at_once():
    calls = []

    def flaky(image):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("model not warmed up")
        if len(calls) == 2:
            return "not a list of sites"
        return pj(image)

    node = holdsite.vision_node(flaky)
    s = Session(seed=1, parts=PARTS, config=external(budget=60), nodes=[node])
    t0 = time.monotonic()
    out = run(s)
    assert out["verdict"] == "emptied", out
    assert time.monotonic() - t0 < 60  # skipped at once, not after the 60 s budget
    assert node.failures == 2 and s.controller.external_stats()["skipped"] == 2
    assert any("RuntimeError: model not warmed up" in n for n in s.controller.notices)
    assert any("TypeError" in n for n in s.controller.notices)


def test_failed_sites_are_masked_by_the_failure_memory():
    """A node that proposes the same empty place on every frame: the controller's own memory
    inhibits it, so the session ends rather than trying it forever."""

    def stubborn(image):
        return [(20.0, 20.0, 0.0, 1.0)]

    s = Session(seed=1, parts={"connecting_rod": 1}, config=external(), nodes=[holdsite.vision_node(stubborn)])
    out = run(s, wall_limit=60)
    assert out["verdict"] != "emptied" or out["parts_removed"] >= 1
    for b in (0, 1):
        failed = [g for g in s.grasps if g.bin == b and g.outcome != msg.grasp_result_t.SUCCESS
                  and abs(g.x_px - 20) < 1 and abs(g.y_px - 20) < 1]
        # [memory] max_failures = 2: after two failures the site is inhibited for good.
        assert len(failed) <= 2, [(g.image_index, g.outcome) for g in failed]
    lists = s.vision["A"] + s.vision["B"]
    assert any(lst.num_holdsites == 0 and lst.inhibited_sites >= 1 for lst in lists)


def test_parallel_sessions_do_not_hear_each_other():
    """Two sessions stepped in turn in one process, each with its own node on its own bus."""
    a, b = Recorder(holdsite.vision_node(pj)), Recorder(holdsite.vision_node(pj))
    frames = {"a": [], "b": []}

    def seen(key):
        def on_message(ch, data):
            if ch in msg.CAMERA:
                im = msg.image_t.decode(data)
                if im.kind == msg.image_t.KIND_BIN:
                    frames[key].append((im.bin, im.request_id))
        return on_message

    sa = Session(seed=1, parts=PARTS, config=external(), nodes=[a], on_message=seen("a"))
    sb = Session(seed=2, parts={"connecting_rod": 2}, config=external(), nodes=[b], on_message=seen("b"))
    going = [sa, sb]
    while going:
        going = [s for s in going if s.run_cycle()]
    for s in (sa, sb):
        assert s.summary()["verdict"] == "emptied"
        assert s.controller.ignored_messages == 0
    # Each node answered exactly its own session's bin frames, once each.
    assert sorted((x.bin, x.request_id) for x in a.answers) == sorted(set(frames["a"]))
    assert sorted((x.bin, x.request_id) for x in b.answers) == sorted(set(frames["b"]))


def test_nodes_with_the_internal_source_are_refused():
    with pytest.raises(ValueError, match='source is "internal"'):
        Session(seed=1, parts={"connecting_rod": 1}, nodes=[holdsite.vision_node(pj)])


@pytest.mark.parametrize("kv, words", [({"source": "remote"}, "vision.source"),
                                       ({"external_budget_seconds": 0.0}, "external_budget_seconds"),
                                       ({"external_budget_seconds": 601.0}, "external_budget_seconds")])
def test_bad_vision_keys_are_refused(kv, words):
    with pytest.raises(ConfigError, match=words):
        Session(seed=1, parts={"connecting_rod": 1}, config=config_text("", extra={"vision": kv}))
