"""Messages: generated at build time, shipped as holdsite.msg, one documented struct per file,
and carried by the memq transport (the in-process default) with the bytes intact."""

from __future__ import annotations

import pathlib
import re

import pytest

import holdsite
from holdsite import _core, msg

ROOT = pathlib.Path(__file__).resolve().parents[2]
LCMTYPES = sorted((ROOT / "lcmtypes").glob("*.lcm"))
REQUIRED = ["image_t", "holdsite_t", "holdsite_list_t", "arm_command_t", "arm_status_t", "grasp_result_t",
            "cycle_stats_t", "clock_t", "heartbeat_t"]
CHANNELS = ["HOLDSITE_CAMERA_A", "HOLDSITE_CAMERA_B", "HOLDSITE_VISION_A", "HOLDSITE_VISION_B", "HOLDSITE_ARM_COMMAND",
            "HOLDSITE_ARM_STATUS", "HOLDSITE_GRASP", "HOLDSITE_STATS", "HOLDSITE_CLOCK", "HOLDSITE_HEARTBEAT"]


def test_every_required_type_and_channel_exists():
    names = {p.stem for p in LCMTYPES}
    assert set(REQUIRED) <= names
    for name in names:
        assert hasattr(msg, name), name
    assert set(CHANNELS) <= set(msg.CHANNELS)


@pytest.mark.parametrize("path", LCMTYPES, ids=lambda p: p.stem)
def test_lcm_file_style(path):
    """One struct per file, package holdsite, every field commented (with a unit or meaning)."""
    text = path.read_text()
    assert re.search(r"^package holdsite;", text, re.M)
    assert len(re.findall(r"^struct ", text, re.M)) == 1
    assert re.search(rf"^struct {path.stem}\b", text, re.M)
    body = text[text.index("{") + 1:text.rindex("}")]
    fields = [ln for ln in body.splitlines()
              if re.match(r"\s*(int8_t|int16_t|int32_t|int64_t|double|float|boolean|byte|string|holdsite\.\w+)\s", ln)]
    assert fields, path.name
    for ln in fields:
        assert "//" in ln, f"{path.name}: field without a comment: {ln.strip()}"


def test_generated_code_is_not_committed():
    """Generated sources live in the build tree only."""
    for p in (ROOT / "python" / "holdsite" / "msg").rglob("*_t.py"):
        pytest.fail(f"generated file in the source tree: {p}")
    assert not list((ROOT / "include").rglob("*_t.hpp"))


def test_python_types_ship_inside_the_package():
    assert pathlib.Path(msg.image_t.__module__.replace(".", "/")).parts[:2] == ("holdsite", "msg")
    assert msg.image_t.__module__.startswith("holdsite.msg.")


def test_roundtrip_and_fingerprint():
    h = msg.holdsite_t()
    h.rank, h.x_px, h.y_px, h.angle_rad = 1, 12.5, 40.0, 0.75
    h.los_point, h.los_direction = [0.3, 0.4, 0.2], [0.0, 0.0, -1.0]
    lst = msg.holdsite_list_t()
    lst.bin, lst.image_index, lst.num_holdsites, lst.holdsites = 1, 7, 1, [h]
    back = msg.holdsite_list_t.decode(lst.encode())
    assert back.holdsites[0].angle_rad == 0.75 and back.image_index == 7 and back.bin == msg.image_t.BIN_B
    with pytest.raises(ValueError):
        msg.clock_t.decode(lst.encode())  # wrong type: the fingerprint differs
    with pytest.raises(ValueError, match="unknown holdsite channel"):
        msg.decode("NOT_A_CHANNEL", b"")


def test_memq_bus_carries_bytes_in_order():
    bus = _core.Bus("memq://")
    sent = []
    for i in range(5):
        c = msg.clock_t()
        c.kind, c.sequence, c.until_utime = msg.clock_t.GRANT, i, 1000 * i
        bus.publish("HOLDSITE_CLOCK", c.encode())
        sent.append(c.encode())
    assert bus.drain() == 5
    got = bus.take()
    assert [d for _, d in got] == sent and {ch for ch, _ in got} == {"HOLDSITE_CLOCK"}
    assert bus.take() == []


def test_cpp_decodes_doubles_python_encoded():
    """Regression: lcm_coretypes.h decodes doubles through an int64 pointer; without
    -fno-strict-aliasing GCC -O3 read every double as 0. The C++ controller must see the values."""
    model = _core.CameraModel.fit(0.1, [(u, v, 0.001 * u, -0.001 * v) for u in range(0, 100, 20) for v in range(0, 100, 25)],
                                  0.2, [(u, v, 0.001 * u, -0.001 * v) for u in range(0, 100, 20) for v in range(0, 100, 25)])
    assert model.plane_point(0, 50, 50) == pytest.approx((0.05, -0.05), abs=1e-9)
    # Through the bus: a TICK decoded by the C++ controller moves its clock.
    bus = _core.Bus("memq://")
    ctl = _core.Controller(bus, "")
    s = msg.arm_status_t()
    s.utime, s.sequence, s.position, s.hand = 1_234_000, 0, [0.6, 0.5, 0.4], "pj"
    bus.publish("HOLDSITE_ARM_STATUS", s.encode())  # the controller acts on a TICK only with its status
    t = msg.clock_t()
    t.kind, t.sequence, t.utime, t.step_utime = msg.clock_t.TICK, 0, 1_234_000, 1000
    bus.publish("HOLDSITE_CLOCK", t.encode())
    bus.drain()
    assert ctl.now_us == 1_234_000
    cmds = [msg.arm_command_t.decode(d) for ch, d in bus.take() if ch == "HOLDSITE_ARM_COMMAND"]
    assert cmds and cmds[0].kind == msg.arm_command_t.MOVE and list(cmds[0].position) == pytest.approx([0.60, 0.66, 0.40])  # HOME


def test_bad_url_names_the_url_and_the_route_hint():
    with pytest.raises(OSError, match="nosuch://x"):
        _core.Bus("nosuch://x")


def test_file_provider_writes_a_log(tmp_path):
    import lcm

    path = tmp_path / "t.lcmlog"
    bus = _core.Bus(f"file://{path}?mode=w")
    hb = msg.heartbeat_t()
    hb.process, hb.message, hb.state = "test", "", msg.heartbeat_t.RUNNING
    bus.publish("HOLDSITE_HEARTBEAT", hb.encode())
    del bus
    events = list(lcm.EventLog(str(path), "r"))
    assert [e.channel for e in events] == ["HOLDSITE_HEARTBEAT"]
    assert msg.heartbeat_t.decode(events[0].data).process == "test"
