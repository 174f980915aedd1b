"""The mailbox sequence number runs 1..65535 and never takes 0: FB_Mailbox reads 0 as an empty
mailbox and never applies it, so a batch numbered 0 would be lost for good."""

from __future__ import annotations

import zenoh

from gateway.core import Gateway
from gateway.tests.conftest import make_config, unique_unit
from testkit.fake_plc import FakePlc


def test_sequence_wraps_from_65535_to_1_never_0(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, _ = zenoh_pair
    gw = Gateway(make_config(unique_unit(), 1), a, pmap=FakePlc().map)
    gw._mbx_seq = 65534  # the next batches are 65535, then the wrap
    assert [gw._next_seq() for _ in range(3)] == [65535, 1, 2]
    gw._mbx_seq = 0  # whatever state it is in, the next is in 1..65535
    assert gw._next_seq() == 1
