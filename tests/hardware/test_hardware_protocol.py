"""The wire protocol, the [device] conversions and the serial transport over a pseudo-terminal pair."""

from __future__ import annotations

import math
import os
import struct
import threading
import zlib

import numpy as np
import pytest
from _helpers import ROOT
from hypothesis import given
from hypothesis import strategies as st

from dipcontrol.errors import ConfigError
from dipcontrol.hardware import protocol as wire
from dipcontrol.hardware.device import ARMED, LOCKSTEP, DeviceConfig
from dipcontrol.hardware.emulator import Emulator, EmulatorConfig
from dipcontrol.hardware.remote import RemoteDevice
from dipcontrol.hardware.server import EmulatorServer
from dipcontrol.hardware.transport import SerialTransport, StreamTransport, open_transport
from dipcontrol.model.params import Params

frames = st.builds(
    wire.Frame,
    st.sampled_from(sorted(wire.FRAME_TYPES)),
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**64 - 1),
    st.binary(max_size=64),
)


@given(frames)
def test_a_frame_round_trips(frame):
    assert wire.decode(wire.encode(frame)) == frame


def test_the_layout_is_the_documented_one():
    """Bytes written by hand from the documented layout decode; the encoder writes the same bytes."""
    payload = struct.pack("<Hf3i", ARMED, 1.5, 10, -2048, 7)
    body = b"\x01\x02" + struct.pack("<IQH", 7, 123456, len(payload)) + payload
    data = b"DC" + body + struct.pack("<I", zlib.crc32(body))
    frame = wire.decode(data)
    assert (frame.type, frame.seq, frame.time_us) == (wire.STATE, 7, 123456)
    assert wire.parse_state(frame.payload) == (ARMED, 1.5, (10, -2048, 7))
    assert wire.encode(frame) == data
    assert len(data) == 18 + len(payload) + 4


@given(frames, st.data())
def test_any_flipped_byte_is_rejected(frame, data):
    raw = bytearray(wire.encode(frame))
    i = data.draw(st.integers(0, len(raw) - 1))
    raw[i] ^= data.draw(st.integers(1, 255))
    with pytest.raises(wire.FrameError):
        wire.decode(bytes(raw))


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        (lambda b: b"XX" + b[2:], "magic"),
        (lambda b: b[:2] + b"\x09" + b[3:], "version"),
        (lambda b: b[:3] + b"\x63" + b[4:], "type"),
        (lambda b: b[:-1], "length"),
        (lambda b: b[:-4] + bytes(4), "crc"),
        (lambda b: b[:5], "short"),
    ],
)
def test_each_check_names_its_reason(edit, reason):
    good = wire.encode(wire.Frame(wire.COMMAND, 1, 2, wire.command_payload(0.5)))
    bad = edit(good)
    if reason in ("version", "type"):  # a consistent CRC, so that the field's own check fires
        bad = bad[:-4] + struct.pack("<I", zlib.crc32(bad[2:-4]))
    with pytest.raises(wire.FrameError) as err:
        wire.decode(bad)
    assert err.value.reason == reason


def test_the_stream_reader_resynchronises_after_garbage_and_split_frames():
    a = wire.encode(wire.Frame(wire.POLL, 1, 10))
    b = wire.encode(wire.Frame(wire.COMMAND, 2, 20, wire.command_payload(-3.0)))
    corrupt = bytearray(a)
    corrupt[10] ^= 0xFF
    stream = b"DDC\x00garbage" + bytes(corrupt) + a + b
    reader = wire.FrameReader()
    got = []
    for i in range(0, len(stream), 5):  # fed in pieces that split headers and payloads
        got += reader.feed(stream[i : i + 5])
    assert [f.seq for f in got] == [1, 2]
    assert wire.parse_command(got[1].payload) == -3.0
    assert reader.rejected >= 1


def test_info_and_state_payloads_round_trip():
    fields = {name: i + 1 for i, name in enumerate(wire.INFO_FIELDS)}
    assert wire.parse_info(wire.info_payload(**fields)) == fields
    with pytest.raises(wire.FrameError):
        wire.parse_state(b"\x00")


# ---------------------------------------------------------------------- [device] conversions
def test_counts_to_si_by_hand():
    """4096 counts per rev: a quarter turn is 1024 counts; 10000 counts per metre: 0.1 m is 1000."""
    table = DeviceConfig(
        counts_per_rev=4096, counts_per_metre=10000, zero_offsets=(500, 100, -100), pose="hanging"
    )
    y = table.measurement([1500, 100 + 1024, -100 - 2048])
    assert np.allclose(y, [0.1, math.pi + math.pi / 2, math.pi - math.pi], atol=1e-12)
    flipped = DeviceConfig(signs=(-1, 1, -1), pose="upright")
    assert np.allclose(flipped.measurement([1000, 1024, 1024]), [-0.1, math.pi / 2, -math.pi / 2])


@given(
    st.lists(st.floats(-0.5, 0.5), min_size=1, max_size=1),
    st.lists(st.floats(-20, 20), min_size=2, max_size=2),
    st.integers(-(10**6), 10**6),
    st.sampled_from(["hanging", "upright"]),
)
def test_counts_and_si_both_ways(cart, angles, offset, pose):
    """counts(measurement(c)) == c exactly, and measurement(counts(y)) is y to half a count."""
    table = DeviceConfig(
        counts_per_rev=2000, counts_per_metre=25000.0, zero_offsets=(offset, -offset, 3), pose=pose
    )
    y = np.array(cart + angles)
    c = table.counts(y)
    assert np.array_equal(table.counts(table.measurement(c)), c)
    half = 0.5 / table.scale
    assert np.all(np.abs(table.measurement(c) - y) <= half + 1e-9)


def test_force_and_command_through_a_motor_constant():
    """A current drive: Kt = 0.1 N m / A on a 2 cm pulley is 5 N per A; 10 N is 2 A, clipped at 3 A."""
    table = DeviceConfig(newton_per_command=0.1 / 0.02, command_limit=3.0)
    assert table.command(10.0) == pytest.approx(2.0)
    assert table.command(100.0) == 3.0 and table.command(-100.0) == -3.0
    assert table.force(table.command(7.5)) == pytest.approx(7.5)


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"counts_per_rev": 0}, "counts_per_rev"),
        ({"pose": "sideways"}, "pose"),
        ({"signs": [1, 2, 1]}, "signs"),
        ({"zero_offsets": [0, 0]}, "one entry per channel"),
        ({"newton_per_command": 0}, "newton_per_command"),
        ({"gain": 1}, "unknown device key"),
    ],
)
def test_bad_device_tables_are_one_line_errors(table, match):
    with pytest.raises(ConfigError, match=match):
        DeviceConfig.from_dict(table)


def test_the_remote_device_follows_the_device_contract_and_the_loop_asks_for_it():
    from dipcontrol.control.state_feedback import StateFeedback
    from dipcontrol.hardware.device import Device
    from dipcontrol.hardware.loop import HilLoop

    assert isinstance(RemoteDevice("udp://127.0.0.1:9"), Device)
    with pytest.raises(ConfigError, match="device contract"):
        HilLoop(object(), DeviceConfig(), StateFeedback(K=np.zeros(6), x_ref=np.zeros(6)))


def test_bad_urls():
    with pytest.raises(ConfigError, match="udp://HOST:PORT"):
        open_transport("tcp://localhost:1")
    with pytest.raises(ConfigError, match="cannot open serial port"):
        open_transport("serial:///dev/does-not-exist")


# ---------------------------------------------------------------------- serial over a pty pair
def test_the_serial_transport_over_a_pseudo_terminal_pair():
    """The emulator on the pty's master end, the host on its slave end through pyserial, the
    same frames: greet, arm, read, command, and a burst of line noise that is skipped."""
    pytest.importorskip("serial")
    master, slave = os.openpty()
    path = os.ttyname(slave)
    emulator = Emulator(Params(), DeviceConfig(), EmulatorConfig(lockstep=True))
    server = EmulatorServer(emulator, StreamTransport(master))
    thread = threading.Thread(target=server.serve, daemon=True)
    thread.start()
    device = RemoteDevice(SerialTransport(path, 115200), timeout=2.0)
    try:
        device.open()
        assert device.lockstep and device.period == pytest.approx(0.002)
        assert device.arm()
        first = device.read()
        assert first.flags & ARMED and first.flags & LOCKSTEP
        assert np.array_equal(first.counts, DeviceConfig().counts([0.0, math.pi, math.pi]))
        device.write(2.5)
        os.write(master, b"\x00DC\x01garbage")  # line noise towards the host
        second = device.read()
        assert second.t_device == pytest.approx(first.t_device + 0.002)
        assert device.applied == 2.5 and emulator.commands == 1
        assert device.rejected.get("stream", 0) >= 1
        assert device.disarm()
    finally:
        server.running = False
        thread.join(timeout=5)
        device.close()
        os.close(master)
        os.close(slave)


def test_the_example_scenarios_load():

    from dipcontrol.hardware.scenario import HilScenario

    folder = ROOT / "examples" / "hil"
    loaded = {p.stem: HilScenario.from_toml(p) for p in sorted(folder.glob("*.toml"))}
    assert set(loaded) == {"balance", "swingup"}
    assert loaded["swingup"].swingup == {"T": 2.0} and loaded["swingup"].loop.start == "hanging"
    assert not loaded["balance"].device.zero_on_arm
    with pytest.raises(ConfigError, match="unknown hardware scenario key"):
        HilScenario.from_dict({"rigg": {}})
