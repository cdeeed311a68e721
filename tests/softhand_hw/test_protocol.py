"""Encoding and decoding against byte strings written out by hand from the published layout:
'::', ID, LEN = data + 2, CMD, data, XOR of CMD and data; big-endian int16."""

import pytest

from softhand_hw.protocol import (
    ACK_OK,
    Command,
    ControlMode,
    Frame,
    Param,
    ParamEntry,
    decode_frame,
    decode_param_list,
    encode_frame,
    encode_param_list,
    pack_int16,
    param_set_data,
    request,
    set_inputs_data,
    unpack_int16,
    watchdog_byte,
    watchdog_timeout_s,
)

H = bytes.fromhex

# (frame, bytes written out by hand)
HAND_WRITTEN = [
    (Frame(1, Command.PING), H("3a3a 01 02 00 00")),
    (Frame(1, Command.GET_MEASUREMENTS), H("3a3a 01 02 84 84")),
    (Frame(1, Command.ACTIVATE, b"\x03"), H("3a3a 01 03 80 03 83")),
    (Frame(1, Command.ACTIVATE, b"\x00"), H("3a3a 01 03 80 00 80")),
    # SET_INPUTS 1000, 0: 0x82 ^ 0x03 ^ 0xe8 = 0x69
    (Frame(1, Command.SET_INPUTS, H("03e8 0000")), H("3a3a 01 06 82 03e8 0000 69")),
    # SET_INPUTS_ACK -200 (0xff38), 0 to device 2: 0x93 ^ 0xff ^ 0x38 = 0x54
    (Frame(2, Command.SET_INPUTS_ACK, H("ff38 0000")), H("3a3a 02 06 93 ff38 0000 54")),
    # SET_WATCHDOG 2 s = 200 cs -> byte 100 = 0x64: 0x8f ^ 0x64 = 0xeb
    (Frame(1, Command.SET_WATCHDOG, b"\x64"), H("3a3a 01 03 8f 64 eb")),
    # GET_PARAM_LIST setting the control mode (list position 4 + 1 = 5) to current (2)
    (Frame(1, Command.GET_PARAM_LIST, H("0005 02")), H("3a3a 01 05 0c 0005 02 0b")),
    # reply: currents 250, 0; positions 12000 (0x2ee0), 0, 0: 0x86^0xfa^0x2e^0xe0 = 0xb2
    (
        Frame(1, Command.GET_CURR_AND_MEAS, H("00fa 0000 2ee0 0000 0000")),
        H("3a3a 01 0c 86 00fa 0000 2ee0 0000 0000 b2"),
    ),
    # reply: ACK_OK
    (Frame(1, ACK_OK), H("3a3a 01 02 01 01")),
    # reply: PING with serial number 5af70001: 0x5a ^ 0xf7 ^ 0x01 = 0xac
    (Frame(1, Command.PING, H("5af70001")), H("3a3a 01 06 00 5af70001 ac")),
]


@pytest.mark.parametrize(("frame", "raw"), HAND_WRITTEN)
def test_encode_matches_hand_written_bytes(frame, raw):
    assert encode_frame(frame) == raw


@pytest.mark.parametrize(("frame", "raw"), HAND_WRITTEN)
def test_decode_hand_written_bytes(frame, raw):
    assert decode_frame(raw) == frame


def test_long_length_reply_pads_to_32_byte_units():
    # GET_INFO reply "OK": real length 32 -> LEN byte 1; 28 zero bytes of padding;
    # checksum 0x06 ^ 0x4f ^ 0x4b = 0x02.
    raw = H("3a3a 01 01 06 4f4b") + bytes(28) + H("02")
    assert encode_frame(Frame(1, Command.GET_INFO, b"OK"), long_length=True) == raw
    assert decode_frame(raw, long_length=True) == Frame(1, Command.GET_INFO, b"OK" + bytes(28))


def test_builders_match_the_layout():
    assert request(1, Command.GET_CURRENTS) == H("3a3a 01 02 85 85")
    assert set_inputs_data(1000) == H("03e8 0000")
    assert set_inputs_data(-1, 32767) == H("ffff 7fff")
    assert param_set_data(Param.CONTROL_MODE, b"\x02") == H("0005 02")
    assert pack_int16([-32768, 1]) == H("8000 0001")
    assert unpack_int16(H("8000 0001 ff38")) == (-32768, 1, -200)


def test_watchdog_byte_is_half_the_centiseconds():
    assert watchdog_byte(2.0) == 100
    assert watchdog_byte(5.0) == 250
    assert watchdog_byte(0.0) == 0
    assert watchdog_timeout_s(100) == 2.0
    assert watchdog_timeout_s(255) == 5.0  # firmware caps at 500 cs
    with pytest.raises(ValueError):
        watchdog_byte(5.5)


@pytest.mark.parametrize(
    ("raw", "why"),
    [
        (H("3a3a 01 02 84 85"), "checksum"),
        (H("3b3a 01 02 84 84"), "header"),
        (H("3a3a 01 03 84 84"), "LEN says"),
        (H("3a3a 01 01 84 84"), "LEN 1"),
        (H("3a3a 01 02 84"), "shorter"),
    ],
)
def test_decode_refuses_broken_frames(raw, why):
    with pytest.raises(ValueError, match=why):
        decode_frame(raw)


def test_encode_refuses_what_does_not_fit():
    with pytest.raises(ValueError):
        encode_frame(Frame(1, 0x84, bytes(127)))
    with pytest.raises(ValueError):
        encode_frame(Frame(256, 0x84))
    with pytest.raises(ValueError):
        pack_int16([40000])
    assert len(encode_frame(Frame(1, 0x84, bytes(126)))) == 4 + 128


def test_param_list_round_trip_and_layout():
    entries = [
        ParamEntry(Param.ID, "id", (7,)),
        ParamEntry(Param.POS_LIMIT, "lim", (0, 19000, -5, 5)),
        ParamEntry(Param.CURRENT_LIMIT, "cur", (1500,)),
    ]
    data = encode_param_list(entries)
    # count 3; id: code 0, type u8 (0), n 1, value 7, name "id"
    assert data[:8] == H("03 00 00 01 07 02") + b"id"
    # position limits: code 8, type i32 (5), n 4, big-endian int32 values
    assert data[8:11] == H("08 05 04")
    assert data[11:27] == H("00000000 00004a38 fffffffb 00000005")
    rows = decode_param_list(data + bytes(20))  # trailing padding is ignored
    assert rows[Param.POS_LIMIT].values == (0, 19000, -5, 5)
    assert rows[Param.CURRENT_LIMIT].values == (1500,)
    with pytest.raises(ValueError):
        decode_param_list(data[:12])


def test_control_mode_codes_are_the_published_ones():
    assert [m.value for m in ControlMode] == [0, 1, 2, 3, 4, 5]
    assert ControlMode.CURRENT == 2
    assert (Command.GET_CURR_AND_MEAS, Command.SET_INPUTS_ACK, Command.GET_CYCLE_TIME) == (
        134,
        147,
        150,
    )
