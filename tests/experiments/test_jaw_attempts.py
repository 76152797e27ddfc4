"""bench/jaw_attempts.py's closing-angle classification (docs/results.md, "Yokes: the closing
angle"), against poses set by hand."""

import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def ja(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "bench"))
    import jaw_attempts

    return jaw_attempts


def quat(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    h = math.radians(deg) / 2
    return [math.cos(h), *(math.sin(h) * a)]


def yoke(pid, centre, q):
    return {"id": pid, "type": "yoke", "quaternion": q, "feature_centre": list(centre)}


def test_rotation_matches_a_quarter_turn(ja):
    R = ja.rotation(quat([0, 0, 1], 90))
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(R.T @ R, np.eye(3))


def test_a_yoke_lying_flat_gripped_across_an_arm(ja):
    # Lying on its broad side: the body's y up (a turn of -90° about x takes y to z).
    q = quat([1, 0, 0], 90)
    part = yoke(4, (0.5, 0.4, 0.10), q)
    R = ja.rotation(q)
    arm_top = np.asarray(part["feature_centre"]) + R @ np.array([0.025, 0.005, 0.05])  # inside the arm
    square = ja.closing_record(arm_top, 0.0, [part], held=-1)  # closing along the body's x
    assert square["piece"] == "arm" and square["part"] == 4 and square["piece_mm"] == 0
    assert square["closing_error_deg"] == pytest.approx(0.0, abs=0.1) and square["axis_tilt_deg"] == pytest.approx(0.0, abs=0.1)
    assert square["band"] == "<15"
    skew = ja.closing_record(arm_top, math.radians(35.0), [part], held=-1)
    assert skew["closing_error_deg"] == pytest.approx(35.0, abs=0.1) and skew["band"] == ">=30"


def test_the_tilt_of_the_axis_the_jaws_close_along(ja):
    # Flat, then rolled 25° about the arm's own axis (the body's z, level): the closing axis x tilts.
    q0, roll = np.array(quat([1, 0, 0], 90)), np.array(quat([0, 0, 1], 25))
    w0, v0, w1, v1 = q0[0], q0[1:], roll[0], roll[1:]
    q = [w0 * w1 - v0 @ v1, *(w0 * v1 + w1 * v0 + np.cross(v0, v1))]  # q0 ∘ roll
    part = yoke(1, (0.5, 0.4, 0.10), q)
    R = ja.rotation(q)
    tcp = np.asarray(part["feature_centre"]) + R @ np.array([0.025, 0.0, 0.04])
    rec = ja.closing_record(tcp, 0.0, [part], held=-1)
    assert rec["axis_tilt_deg"] == pytest.approx(25.0, abs=0.2)
    assert rec["closing_error_deg"] == pytest.approx(0.0, abs=0.2)  # square in plan


def test_the_held_part_is_preferred_and_nothing_far_is_named(ja):
    flat = quat([1, 0, 0], 90)
    a, b = yoke(1, (0.50, 0.40, 0.10), flat), yoke(2, (0.52, 0.40, 0.11), flat)
    tcp = np.array([0.52, 0.40, 0.11])
    assert ja.closing_record(tcp, 0.0, [a, b], held=1)["part"] == 1
    assert ja.closing_record(np.array([0.9, 0.9, 0.1]), 0.0, [a, b], held=-1) is None
