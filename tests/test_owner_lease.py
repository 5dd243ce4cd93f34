"""The lease runs per agent: an owner keeps every UAV it owns while any of its commands is
accepted, and loses them only after it has been silent for a lease."""

from __future__ import annotations

from acs_bridge.ownership import OwnerBook


def test_an_owner_commanding_one_uav_keeps_the_others() -> None:
    book = OwnerBook(lease_s=1.0)
    book.claim("alpha", ["uav_0", "uav_1"], now=0.0)
    for now in (0.8, 1.6, 2.4):                 # alpha goes on commanding uav_0 only
        assert book.check("alpha", ["uav_0"], now) is None
        book.claim("alpha", ["uav_0"], now)
        conflict = book.check("bravo", ["uav_1"], now + 0.1)
        assert conflict is not None and conflict.owner == "alpha" and conflict.uavs == ("uav_1",)
    assert book.check("bravo", ["uav_1"], 2.4 + 1.01) is None   # silent for a lease: free
    book.claim("bravo", ["uav_1"], 3.5)
    assert book.owners() == {"uav_0": "alpha", "uav_1": "bravo"}
    assert book.check("alpha", ["uav_1"], 3.6).owner == "bravo"


def test_shared_control_has_no_owner() -> None:
    book = OwnerBook(lease_s=1.0, shared=True)
    book.claim("alpha", ["uav_0"], 0.0)
    assert book.check("bravo", ["uav_0"], 0.1) is None and book.owners() == {}
