"""The project's CAN mapping, against payloads written out by hand from docs/can_mapping.md."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from softhand_hw.can_mapping import Reassembler, reply_id, request_id, segment
from softhand_hw.protocol import Frame

H = bytes.fromhex


def test_identifiers():
    assert request_id(1) == 0x201
    assert request_id(0) == 0x200  # broadcast
    assert reply_id(1) == 0x301
    assert reply_id(254) == 0x3FE


def test_single_frame_payloads():
    assert segment(0x00, b"") == [H("01 00")]  # PING
    assert segment(0x82, H("03e8 0000")) == [H("05 82 03e8 0000")]  # SET_INPUTS 1000, 0
    assert segment(0x84, H("0001 0002 0003")) == [H("07 84 000100020003")]


def test_segmented_payloads():
    # GET_CURR_AND_MEAS reply: CMD + 10 data bytes = 11 -> first frame 0x10 0x0b + 6 bytes,
    # then one consecutive frame 0x21 + the last 5.
    data = H("00fa 0000 2ee0 0000 0000")
    assert segment(0x86, data) == [H("10 0b 86 00fa 0000 2e"), H("21 e0 0000 0000")]


def test_sequence_numbers_wrap_after_15():
    parts = segment(0x06, bytes(range(200)))
    assert [p[0] for p in parts[1:18]] == [0x20 | (i & 0xF) for i in range(1, 18)]


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 255), st.binary(max_size=600), st.integers(1, 254))
def test_reassembly_recovers_every_message(command, data, device_id):
    r = Reassembler()
    out = [r.feed(reply_id(device_id), p) for p in segment(command, data)]
    assert out[:-1] == [None] * (len(out) - 1)
    assert out[-1] == Frame(device_id, command, data)


def test_missing_consecutive_frame_is_dropped_and_counted():
    r = Reassembler()
    parts = segment(0x06, bytes(30))
    assert r.feed(0x301, parts[0]) is None
    assert r.feed(0x301, parts[2]) is None  # part 1 lost
    assert r.counters.bad_sequence == 1
    # the next whole message still comes through
    for p in segment(0x84, H("0001")):
        frame = r.feed(0x301, p)
    assert frame == Frame(1, 0x84, H("0001"))


def test_new_message_abandons_a_truncated_one():
    r = Reassembler()
    r.feed(0x301, segment(0x06, bytes(30))[0])
    assert r.feed(0x301, H("02 85 00")) == Frame(1, 0x85, H("00"))
    assert r.counters.truncated == 1


@pytest.mark.parametrize("payload", [b"", H("00"), H("09 00"), H("f0 00"), H("10 05 00")])
def test_malformed_headers_are_refused(payload):
    r = Reassembler()
    assert r.feed(0x301, payload) is None
    assert r.counters.bad_header == 1
