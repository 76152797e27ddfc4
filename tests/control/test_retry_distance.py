"""An image's next attempt after a failed one (issue 13, tuning seeds): the pile around a failed
grasp has moved since the image, so the next attempt goes first to the list's first holdsite at
least [session] retry_distance from every failed attempt of that image; 0 keeps the list's order."""

import math

import pytest

pytest.importorskip("holdsite.sim")
from holdsite import msg  # noqa: E402
from holdsite.harness import Session  # noqa: E402
from holdsite.msg import grasp_result_t as GR  # noqa: E402

M_PER_PX = 0.0028  # about the calibrated floor's scale: the test's pixel margins allow for the difference


def _session(retry_m: float, seed: int = 1006, attempts: int = 20):
    # Yokes: more of their attempts fail than rods' (docs/results.md), so 20 attempts give as many
    # later attempts to judge (4 each way on seed 1006) as 32 on rods, in 25 s rather than 70.
    lists = {}

    def on_message(ch, data):
        if ch in msg.VISION:
            m = msg.holdsite_list_t.decode(data)
            lists[("AB"[msg.VISION.index(ch)], m.image_index)] = [(h.x_px, h.y_px) for h in m.holdsites]

    s = Session(seed=seed, parts={"yoke": 20}, config=f"[session]\nretry_distance = {retry_m}", on_message=on_message)
    while len(s.grasps) < attempts and s.run_cycle():
        pass
    assert not s.controller.error, s.controller.error
    images = {}
    for g in s.grasps:
        images.setdefault(("AB"[g.bin], g.image_index), []).append(g)
    return lists, images


def _px(a, b):
    return math.hypot(a[0] - b[0], a[1] - b[1])


def test_the_next_attempt_goes_far_from_the_failed_ones():
    r_px = 0.056 / M_PER_PX
    for retry, moved_up in ((0.056, True), (0.0, False)):
        lists, images = _session(retry)
        later = reordered = 0
        for key, gs in images.items():
            lst = lists.get(key)
            if lst is None:
                continue
            for k, g in enumerate(gs[1:], start=1):
                failed = [(p.x_px, p.y_px) for p in gs[:k] if p.outcome != GR.SUCCESS]
                site = (g.x_px, g.y_px)
                tried = [(p.x_px, p.y_px) for p in gs[:k]]
                rest = [h for h in lst if min(_px(h, t) for t in tried) > 0.5]
                if not rest or not failed:
                    continue
                later += 1
                far = [h for h in rest if min(_px(h, f) for f in failed) >= r_px * 1.05]
                if _px(site, rest[0]) > 1.5:  # not the list's next one (to the aimed centre's pixel)
                    reordered += 1
                if retry > 0 and far:
                    # Far from every failed attempt (the calibration's scale differs a little from M_PER_PX).
                    assert min(_px(site, f) for f in failed) >= r_px * 0.9, (key, k, site, failed)
        assert later >= 3  # the session had later attempts to judge
        if moved_up:
            assert reordered > 0
        else:
            assert reordered == 0
