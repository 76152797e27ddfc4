"""`holdsite spy`: counting and decoding (unit), `--once` over UDP, and the live view in tmux."""

import json
import os
import random
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

lcm = pytest.importorskip("lcm")

from holdsite import spy as spymod  # noqa: E402
from conftest import on_the_bus  # noqa: E402

BIN = Path(sys.executable).parent
DEMO = """package spydemo;
// A test-only type, generated at test time like the project's own.
struct demo_t { int64_t utime; double value; int16_t n; int32_t items[n]; }
"""


@pytest.fixture(scope="module")
def demo_types(tmp_path_factory):
    d = tmp_path_factory.mktemp("types")
    (d / "demo_t.lcm").write_text(DEMO)
    subprocess.run([str(BIN / "lcm-gen"), "-p", "demo_t.lcm"], cwd=d, check=True)
    sys.path.insert(0, str(d))
    import spydemo

    yield d, spydemo
    sys.path.remove(str(d))


def demo_msg(spydemo, k):
    m = spydemo.demo_t()
    m.utime, m.value, m.n, m.items = k, k / 2, 3, [k, k + 1, k + 2]
    return m.encode()


def test_counts_rates_and_decoding(demo_types):
    _, spydemo = demo_types
    t = [100.0]
    spy = spymod.Spy(spymod.load_types(("spydemo",)), clock=lambda: t[0])
    for k in range(10):
        t[0] += 0.1
        spy.handle("DEMO", demo_msg(spydemo, k))
    spy.handle("FOREIGN", b"\x01\x02\x03\x04\x05\x06\x07\x08payload")
    good = demo_msg(spydemo, 1)
    spy.handle("TRUNC", good[:-3])
    spy.handle("TINY", b"\x00\x01")
    rows = {r["channel"]: r for r in spy.rows()}
    assert rows["DEMO"]["type"] == "demo_t" and rows["DEMO"]["count"] == 10
    assert rows["DEMO"]["rate_hz"] == pytest.approx(10.0, rel=0.05)  # 10 messages in the last second
    assert rows["DEMO"]["bandwidth_Bps"] > 0
    assert rows["FOREIGN"]["type"].startswith("unknown (fingerprint 0102030405060708")
    assert rows["TRUNC"]["type"] == "demo_t (malformed)" and rows["TRUNC"]["malformed"] == 1
    assert rows["TINY"]["type"] == "malformed (2 bytes)"
    assert spy.decoded("DEMO") == {"utime": 9, "value": 4.5, "n": 3, "items": [9, 10, 11]}
    assert "malformed" in spy.decoded("TRUNC")
    text = spymod.render(spy.rows(), "DEMO", spy.decoded("DEMO"))
    assert "DEMO" in text and '"items"' in text


def test_holdsite_types_are_registered():
    reg = spymod.load_types()
    try:
        import holdsite.msg  # noqa: F401
    except ImportError:
        pytest.skip("holdsite.msg is built with the controller")
    assert len(reg) >= 8


def _url():
    return f"udpm://239.255.76.67:{random.randint(7700, 7990)}?ttl=0"


def _publisher(url, spydemo, stop, hz=50):
    lc = lcm.LCM(url)
    k = 0
    while not stop.is_set():
        lc.publish("HOLDSITE_TEST", demo_msg(spydemo, k))
        k += 1
        time.sleep(1.0 / hz)


def _env(types_dir):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(types_dir) + os.pathsep + env.get("PYTHONPATH", "")
    return env


@on_the_bus
def test_once_json_over_udp(demo_types):
    types_dir, spydemo = demo_types
    url = _url()
    stop = threading.Event()
    th = threading.Thread(target=_publisher, args=(url, spydemo, stop), daemon=True)
    th.start()
    try:
        p = subprocess.run([str(BIN / "holdsite"), "spy", "--once", "--json", "--duration", "1.5", "--lcm-url", url,
                            "--types", "spydemo", "--channel", "HOLDSITE_TEST"],
                           capture_output=True, text=True, timeout=30, env=_env(types_dir))
    finally:
        stop.set()
        th.join()
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    (row,) = [r for r in out["channels"] if r["channel"] == "HOLDSITE_TEST"]
    assert row["type"] == "demo_t" and row["count"] > 20
    assert 20 < row["rate_hz"] < 80
    assert out["latest"]["HOLDSITE_TEST"]["n"] == 3


def _two_channels(url, spydemo, stop, hz=50):
    lc = lcm.LCM(url)
    k = 0
    while not stop.is_set():
        lc.publish("HOLDSITE_TEST", demo_msg(spydemo, k))
        lc.publish("OTHER_TEST", demo_msg(spydemo, 1000 + k))
        lc.publish("FOREIGN_TEST", b"\x01\x02\x03\x04\x05\x06\x07\x08payload")
        k += 1
        time.sleep(1.0 / hz)


@on_the_bus
def test_once_json_gives_the_latest_message_of_every_channel(demo_types):
    types_dir, spydemo = demo_types
    url = _url()
    stop = threading.Event()
    th = threading.Thread(target=_two_channels, args=(url, spydemo, stop), daemon=True)
    th.start()
    try:
        p = subprocess.run([str(BIN / "holdsite"), "spy", "--once", "--json", "--duration", "1.0", "--lcm-url", url,
                            "--types", "spydemo"], capture_output=True, text=True, timeout=30, env=_env(types_dir))
    finally:
        stop.set()
        th.join()
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    names = {r["channel"] for r in out["channels"]}
    assert {"HOLDSITE_TEST", "OTHER_TEST", "FOREIGN_TEST"} <= names
    assert set(out["latest"]) == names
    assert out["latest"]["HOLDSITE_TEST"]["n"] == 3 and out["latest"]["OTHER_TEST"]["utime"] >= 1000
    assert "unknown" in out["latest"]["FOREIGN_TEST"]


@pytest.mark.parametrize("module, words", [("no_such_module_xyz", "cannot import"), ("json", "no LCM types")])
def test_types_that_are_not_there_are_an_error(module, words):
    p = subprocess.run([str(BIN / "holdsite"), "spy", "--once", "--duration", "0.1", "--types", module,
                        "--lcm-url", "memq://"], capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and f"--types {module}" in p.stderr and words in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


def test_bad_url_is_a_clear_error():
    p = subprocess.run([str(BIN / "holdsite"), "spy", "--once", "--lcm-url", "bogus://nowhere"],
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and "bogus://nowhere" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed")
@on_the_bus
def test_live_view_in_a_real_terminal(demo_types):
    types_dir, spydemo = demo_types
    url = _url()
    session = f"spy{os.getpid()}"
    stop = threading.Event()
    th = threading.Thread(target=_publisher, args=(url, spydemo, stop), daemon=True)
    th.start()
    env = _env(types_dir)
    cmd = f"{BIN / 'holdsite'} spy --lcm-url '{url}' --types spydemo --interval 0.2"
    try:
        subprocess.run(["tmux", "new-session", "-d", "-s", session, "-x", "120", "-y", "40", cmd], check=True, env=env)

        def screen():
            return subprocess.run(["tmux", "capture-pane", "-p", "-t", session], capture_output=True, text=True).stdout

        deadline = time.time() + 10
        while "HOLDSITE_TEST" not in screen() and time.time() < deadline:
            time.sleep(0.2)
        text = screen()
        assert "HOLDSITE_TEST" in text and "demo_t" in text
        assert '"items"' in text  # the selected channel's decoded fields
        subprocess.run(["tmux", "send-keys", "-t", session, "q"], check=True)
        deadline = time.time() + 5
        while time.time() < deadline:
            if subprocess.run(["tmux", "has-session", "-t", session], capture_output=True).returncode != 0:
                break
            time.sleep(0.1)
        else:
            pytest.fail("spy did not quit on 'q'")
    finally:
        stop.set()
        th.join()
        subprocess.run(["tmux", "kill-session", "-t", session], capture_output=True)
