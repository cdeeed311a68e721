"""The streaming decoder: junk is skipped and counted, valid frames always come through."""

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from softhand_hw.decoder import INFO_QUERY_FRAME, FrameDecoder
from softhand_hw.protocol import (
    LONG_REPLY_COMMANDS,
    Frame,
    encode_frame,
    reply_lengths,
)

H = bytes.fromhex
LENGTHS = reply_lengths()
GET_MEAS_REPLY = H("3a3a 01 08 84 0001 0002 0003 84")  # 0x84 ^ 1 ^ 2 ^ 3 = 0x84


def host_decoder(device_id=1) -> FrameDecoder:
    return FrameDecoder(
        device_id=device_id, lengths=LENGTHS, long_length_commands=LONG_REPLY_COMMANDS
    )


def test_one_frame_split_anywhere():
    for cut in range(1, len(GET_MEAS_REPLY)):
        d = host_decoder()
        assert d.feed(GET_MEAS_REPLY[:cut]) == []
        assert d.feed(GET_MEAS_REPLY[cut:]) == [Frame(1, 0x84, H("0001 0002 0003"))]
        assert d.buffered == b""


def test_garbage_is_counted_and_skipped():
    d = host_decoder()
    assert d.feed(b"hello" + GET_MEAS_REPLY + b"xy") == [Frame(1, 0x84, H("000100020003"))]
    assert d.counters.garbage_bytes == 7
    assert d.counters.frames == 1


def test_bad_checksum_is_counted_and_the_next_frame_found():
    bad = GET_MEAS_REPLY[:-1] + b"\x00"
    d = host_decoder()
    assert d.feed(bad + GET_MEAS_REPLY) == [Frame(1, 0x84, H("000100020003"))]
    assert d.counters.bad_checksum == 1


def test_wrong_length_for_the_command_is_refused():
    # GET_CURRENTS must carry 2 x int16; this one carries 3 (valid checksum).
    frame = encode_frame(Frame(1, 0x85, H("0001 0002 0003")))
    d = host_decoder()
    assert d.feed(frame) == []
    assert d.counters.bad_length == 1
    # LEN <= 1 and LEN > 128 are dropped like the firmware does
    d = FrameDecoder()
    assert d.feed(H("3a3a 01 01 84") + H("3a3a 01 81 84")) == []
    assert d.counters.bad_length == 2


def test_frames_for_another_device_are_refused():
    d = host_decoder(device_id=2)
    assert d.feed(GET_MEAS_REPLY) == []
    assert d.counters.wrong_id == 1


def test_truncated_frame_does_not_hold_back_the_next_one():
    # A frame cut short (its LEN promises more) followed by a whole frame: the whole one is
    # delivered at once, without waiting for bytes that will never come.
    long_frame = encode_frame(Frame(1, 0x84, bytes(40)))
    d = host_decoder()
    assert d.feed(long_frame[:10] + GET_MEAS_REPLY) == [Frame(1, 0x84, H("000100020003"))]
    assert d.counters.truncated == 1
    # one whose end is swallowed by the next frame fails its checksum instead
    d = host_decoder()
    assert d.feed(GET_MEAS_REPLY[:7] + GET_MEAS_REPLY) == [Frame(1, 0x84, H("000100020003"))]
    assert d.counters.bad_checksum == 1


def test_long_length_reply():
    raw = encode_frame(Frame(1, 0x06, b"SoftHand"), long_length=True)
    assert raw[3] == 1
    assert host_decoder().feed(raw) == [Frame(1, 0x06, b"SoftHand" + bytes(22))]


def test_info_query_is_recognised_when_enabled():
    d = FrameDecoder(info_query=True)
    assert d.feed(b"?\r") == []
    assert d.feed(b"\n" + H("3a3a 01 02 00 00")) == [INFO_QUERY_FRAME, Frame(1, 0, b"")]
    assert FrameDecoder().feed(b"?\r\n") == []


def test_recent_bytes_keep_the_tail():
    d = FrameDecoder()
    d.feed(bytes(range(50)))
    d.feed(bytes(range(50, 100)))
    assert d.recent_bytes() == bytes(range(36, 100))


# -- properties --------------------------------------------------------------------------------


@st.composite
def reply_frames(draw, device_id=None):
    """A valid reply as the host sees it: a command of the schema, a data length it allows."""
    command = draw(st.sampled_from(sorted(LENGTHS)))
    sizes = sorted(n for n in LENGTHS[command] if n <= 200)
    data = draw(st.binary(min_size=(n := draw(st.sampled_from(sizes))), max_size=n))
    dev = device_id if device_id is not None else draw(st.integers(1, 254))
    long = command in LONG_REPLY_COMMANDS
    if long:  # the encoder pads long-form data itself; draw only what it will not add
        data = data[: n - 31] if n >= 31 else data
    return Frame(dev, command, data), long


def chunked(draw, raw: bytes) -> list[bytes]:
    cuts = sorted(draw(st.lists(st.integers(0, len(raw)), max_size=8)))
    return [raw[a:b] for a, b in zip([0, *cuts], [*cuts, len(raw)], strict=True)]


@settings(max_examples=300, deadline=None)
@given(st.data(), st.binary(max_size=3000), st.booleans())
def test_random_bytes_never_crash_and_deliver_only_valid_frames(data, raw, with_schema):
    d = host_decoder() if with_schema else FrameDecoder(info_query=True)
    delivered = []
    for chunk in chunked(data.draw, raw):
        delivered += d.feed(chunk)
    assert d.counters.frames == sum(f is not INFO_QUERY_FRAME for f in delivered)
    for f in delivered:
        if f is not INFO_QUERY_FRAME:
            assert encode_frame(f) in raw or f.command in LONG_REPLY_COMMANDS


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_a_frame_with_any_single_corrupted_byte_is_never_accepted(data):
    frame, long = data.draw(reply_frames())
    # A frame whose data holds a complete frame of its own is two frames: out of scope.
    assume(b"::" not in frame.data)
    raw = bytearray(encode_frame(frame, long_length=long))
    i = data.draw(st.integers(0, len(raw) - 1))
    raw[i] ^= data.draw(st.integers(1, 255))
    d = host_decoder(frame.device_id)
    assert d.feed(bytes(raw)) == []


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_valid_frames_in_noise_are_all_recovered(data):
    frames = data.draw(st.lists(reply_frames(device_id=7), min_size=1, max_size=6))
    noise = data.draw(
        st.lists(st.binary(max_size=60), min_size=len(frames) + 1, max_size=len(frames) + 1)
    )
    stream = noise[0]
    for (frame, long), junk in zip(frames, noise[1:], strict=True):
        stream += encode_frame(frame, long_length=long) + junk
    d = host_decoder(7)
    got = []
    for chunk in chunked(data.draw, stream):
        got += d.feed(chunk)
    want = [encode_frame(f, long_length=lg) for f, lg in frames]
    have = [encode_frame(f, long_length=f.command in LONG_REPLY_COMMANDS) for f in got]
    it = iter(have)
    assert all(w in it for w in want), "a valid frame was lost"
