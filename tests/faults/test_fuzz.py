"""Fuzzing the message decoders and the image entry points, bounded (hypothesis; a few seconds).

The C++ decoders are reached the way a stray datagram reaches them: published on a bus that a
real Controller and CellServer listen to. Nothing may crash; whatever cannot be decoded is
counted (Controller.ignored_messages, CellServer.ignored) and the controller keeps working."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import holdsite
from holdsite import _core, msg

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

CONTROLLER_CHANNELS = ["HOLDSITE_CLOCK", "HOLDSITE_ARM_STATUS", "HOLDSITE_CAMERA_A", "HOLDSITE_CAMERA_B", "HOLDSITE_HEARTBEAT"]
TYPES = [msg.clock_t, msg.arm_status_t, msg.image_t, msg.image_t, msg.heartbeat_t]


def _valid(t):
    m = t()
    if t is msg.image_t:
        m.width, m.height, m.size, m.data = 4, 4, 16, bytes(range(16))
    if t is msg.arm_status_t:
        m.num_held, m.held_part_ids = 2, [3, 4]
    if t is msg.heartbeat_t:
        m.process, m.message = "x", "y"
    return m.encode()


# A message of ours with some bytes changed, cut short or extended: the cases that pass the
# fingerprint and reach the field decoders (random bytes almost never do).
mutated = st.tuples(st.integers(0, len(CONTROLLER_CHANNELS) - 1),
                    st.lists(st.tuples(st.integers(0, 400), st.integers(0, 255)), max_size=6),
                    st.integers(0, 400), st.binary(max_size=16))


@pytest.fixture(scope="module")
def controller():
    bus = _core.Bus("memq://", r"(?!)")
    return bus, _core.Controller(bus, "")


@FAST
@given(data=st.binary(max_size=300), ch=st.sampled_from(CONTROLLER_CHANNELS))
def test_controller_survives_random_bytes(controller, data, ch):
    bus, ctl = controller
    before = ctl.ignored_messages
    bus.publish(ch, data)
    bus.drain()
    assert ctl.ignored_messages == before + 1  # none of it is a message of ours
    assert ctl.error == ""


@FAST
@given(m=mutated)
def test_controller_survives_damaged_messages(controller, m):
    bus, ctl = controller
    k, flips, cut, tail = m
    raw = bytearray(_valid(TYPES[k]))
    for pos, val in flips:
        if 8 <= pos < len(raw):  # past the fingerprint
            raw[pos] = val
    raw = bytes(raw[: max(8, cut)]) + tail
    bus.publish(CONTROLLER_CHANNELS[k], raw)
    bus.drain()  # must not raise or crash; decodable ones are acted on (stale, unsolicited) or counted
    assert ctl.error == ""


def test_huge_or_negative_pixel_count_is_ignored_without_allocating():
    bus = _core.Bus("memq://", r"(?!)")
    ctl = _core.Controller(bus, "")
    before = ctl.ignored_messages
    for n in (-7, 0x7FFFFFFF, 17):
        raw = bytearray(_valid(msg.image_t))
        raw[38:42] = struct.pack(">i", n)
        bus.publish("HOLDSITE_CAMERA_A", bytes(raw))
        bus.drain()
    assert ctl.ignored_messages == before + 3
    assert any("bytes of pixels" in n for n in ctl.notices)


@pytest.fixture(scope="module")
def cell_server():
    pytest.importorskip("holdsite.sim")
    from holdsite.sim import Cell

    bus = _core.Bus("memq://", r"(?!)")
    cell = Cell(seed=0, parts={"connecting_rod": 0})
    return bus, cell.serve(bus), cell


@FAST
@given(data=st.binary(max_size=200), ch=st.sampled_from(["HOLDSITE_ARM_COMMAND", "HOLDSITE_CAMERA_REQUEST", "HOLDSITE_CLOCK", "HOLDSITE_STATS"]))
def test_cell_server_survives_random_bytes(cell_server, data, ch):
    bus, server, _ = cell_server
    before = server.ignored
    bus.publish(ch, data)
    bus.drain()
    assert server.ignored == before + 1


@FAST
@given(data=st.binary(max_size=200), t=st.sampled_from(list(msg.CHANNELS.values())))
def test_python_decoders_raise_only_decode_errors(data, t):
    try:
        t.decode(data)
    except (ValueError, struct.error, UnicodeDecodeError, IndexError):
        pass  # a clear refusal; anything else (or a hang) is a bug


images = st.one_of(
    st.tuples(st.integers(0, 40), st.integers(0, 40)).flatmap(
        lambda hw: st.sampled_from([np.uint8, np.uint16, np.float32, np.int64, bool]).map(
            lambda dt: np.random.default_rng(hw[0] * 41 + hw[1]).integers(0, 255, size=hw).astype(dt))),
    st.just(np.zeros((3, 3, 3), np.uint8)),
    st.just(np.zeros((), np.uint8)),
    st.just(np.full((20, 20), np.nan, np.float32)),
    st.just(np.zeros((16, 16), np.uint8)[:, ::2]),
)


@FAST
@given(img=images)
def test_detect_accepts_or_refuses_clearly(img):
    try:
        sites = holdsite.detect(img)
    except (ValueError, TypeError) as e:
        assert str(e)  # refused with a message
        return
    assert isinstance(sites, list)


pgm_headers = st.builds(lambda w, h, m: f"P5\n{w} {h}\n{m}\n".encode(), st.integers(-2, 70), st.integers(-2, 70),
                        st.sampled_from([0, 1, 255, 256, 65535, 70000]))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=400), header=st.one_of(st.just(b"\x89PNG\r\n\x1a\n"), pgm_headers), suffix=st.sampled_from([".png", ".pgm"]))
def test_detect_cli_on_random_files(tmp_path_factory, data, header, suffix, capsys):
    from holdsite import cli

    p = tmp_path_factory.mktemp("fz") / ("x" + suffix)
    p.write_bytes(header + data)
    rc = cli.main(["detect", str(p), "--json"])
    assert rc in (0, 2)
    if rc == 2:
        assert str(p) in capsys.readouterr().err  # the error names the file
