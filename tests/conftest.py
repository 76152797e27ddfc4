"""Shared by every room: whether UDP multicast works on this host (tests of real processes over
udpm:// skip, saying how to enable it, when it does not). Tests import it as `conftest`: pytest
puts this folder on sys.path for the conftest."""
from __future__ import annotations

import functools

import pytest

NO_MULTICAST = "no multicast route on loopback (ip route add 224.0.0.0/4 dev lo)"


@functools.cache
def udp_works() -> bool:
    from holdsite import _core

    try:
        bus = _core.Bus("udpm://239.255.76.67:7667?ttl=0")
    except OSError:
        return False
    bus.publish("HOLDSITE_SELFTEST", b"x")
    return bus.handle_until("HOLDSITE_SELFTEST", 10, 500) > 0


needs_udp = pytest.mark.skipif(not udp_works(), reason=NO_MULTICAST)
# For a test on the bus that decides for itself what to do without multicast; needs_udp implies it.
on_the_bus = pytest.mark.xdist_group("udp")


def pytest_collection_modifyitems(items):
    for item in items:
        if any(m.kwargs.get("reason") == NO_MULTICAST for m in item.iter_markers("skipif")):
            item.add_marker(on_the_bus)
