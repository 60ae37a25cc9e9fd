"""Classic CAN (8-byte frames) on python-can's virtual bus, and python-can's own configuration."""

from __future__ import annotations

import itertools
from pathlib import Path

import can
import cantools
import pytest
from neuroctl.runtime.transport.can_classic import DBC_CLASSIC_PATH, Assembler, classic_dbc, piece_id, split
from neuroctl.runtime.transport.can_transport import CanTransport, pack_sample
from neuroctl.runtime.transport.config import transport_from_config
from neuroctl.runtime.yamlconf import ConfigError, Section

_channels = itertools.count()


def channel() -> str:
    return f"neuroctl-classic-{next(_channels)}"


def test_a_sample_frame_goes_as_pieces_and_comes_back_byte_for_byte():
    frame = pack_sample(0x100, 7, 42, 99, 3.5, [1.25, -2.5], [10.0, 20.0])
    pieces = split("y", frame)
    assert [p for p, _ in pieces] == [0, 1, 2, 3, 4, 5, 7]        # HEAD, TIME, 4 doubles, TAIL
    assert all(len(d) == 8 for _, d in pieces)
    asm = Assembler("y")
    out = [asm.add(p, d) for p, d in pieces]
    assert out[:-1] == [None] * 6 and out[-1] == frame and asm.incomplete == 0
    keyed = pack_sample(0x100, 0, 1, 99, 0.0, [1.0], (), key=b"k" * 32)
    assert [p for p, _ in split("y", keyed)] == [0, 1, 2, 5, 6, 7]    # the MAC in V3, V4
    asm.add(0, pieces[0][1])
    assert asm.add(0, pieces[0][1]) is None and asm.incomplete == 1   # an unfinished frame is counted


def test_the_classic_dbc_is_generated_and_decodes_the_pieces():
    assert DBC_CLASSIC_PATH.read_text() == classic_dbc()
    db = cantools.database.load_file(str(DBC_CLASSIC_PATH))
    assert all(m.length == 8 for m in db.messages) and len(db.messages) == 32
    frame = pack_sample(0x101, 3, 1234, 5, 17.0, [61.5])
    got = {db.get_message_by_frame_id(piece_id(0, "u", p)).name: db.decode_message(piece_id(0, "u", p), d)
           for p, d in split("u", frame)}
    assert got["NCC_U_HEAD"]["Seq"] == 1234 and got["NCC_U_HEAD"]["Count"] == 1
    assert got["NCC_U_TIME"]["Time"] == 17.0 and got["NCC_U_V0"]["Value"] == 61.5
    assert piece_id(23, "status", 7) == 0x7FF


def test_classic_transports_exchange_samples_in_8_byte_frames_only():
    ch = channel()
    ctrl = CanTransport("controller", 1, 1, interface="virtual", channel=ch, fd=False)
    plant = CanTransport("plant", 1, 1, interface="virtual", channel=ch, fd=False)
    sniff = can.Bus(interface="virtual", channel=ch)
    ctrl.open(), plant.open()
    try:
        plant.send("y", 0, 0.0, [2.5], u_applied=[40.0])
        got = ctrl.recv(2.0)
        assert got.values.tolist() == [2.5] and got.u_applied.tolist() == [40.0]
        ctrl.send("u", 0, 0.0, [41.0])
        assert plant.recv(2.0).values.tolist() == [41.0]
        frames = []
        while (m := sniff.recv(0.1)) is not None:
            frames.append(m)
        assert len(frames) == 5 + 4 and all(not m.is_fd and len(m.data) == 8 for m in frames)
        assert {m.arbitration_id for m in frames} <= set(range(0x500, 0x520))
        # A frame that lost a piece fails its CRC: taken whole or not at all.
        frame = pack_sample(ctrl.frame_id("y"), 1, 1, plant.stream, 1.0, [3.0])
        for p, d in split("y", frame):
            if p != 1:  # TIME lost
                sniff.send(can.Message(arbitration_id=piece_id(0, "y", p), data=d, is_extended_id=False))
        assert ctrl.recv(0.3) is None and ctrl.counters.rejected.get("bad_crc") == 1
    finally:
        ctrl.close(), plant.close(), sniff.shutdown()


def test_a_poll_takes_a_frame_already_waiting_in_pieces_fd_or_classic():
    """recv(0) is how a loop woken late takes the measurement that came before its tick."""
    for fd in (True, False):
        ch = channel()
        ctrl = CanTransport("controller", 1, 1, interface="virtual", channel=ch, fd=fd)
        plant = CanTransport("plant", 1, 1, interface="virtual", channel=ch, fd=fd)
        ctrl.open(), plant.open()
        try:
            assert ctrl.recv(0.0) is None
            plant.send("y", 0, 0.0, [2.5])
            got = ctrl.recv(0.0)
            assert got is not None and got.values.tolist() == [2.5], fd
            assert ctrl.recv(0.0) is None
        finally:
            ctrl.close(), plant.close()


def can_section(**keys) -> Section:
    return Section({"kind": "can", **keys}, "deploy.yaml")


def test_interface_channel_and_options_pass_through_to_python_can():
    ch = channel()
    tr = transport_from_config(can_section(interface="virtual", channel=ch, fd=False,
                                           options={"rx_queue_size": 5}), "controller", 1, 1)
    tr.open()
    try:
        assert tr._bus.queue.maxsize == 5 and tr.fd is False
    finally:
        tr.close()
    for bad, key in (({"interface": "virtal"}, "interface"), ({"options": {"fd": True}}, "options.fd"),
                     ({"interface": "virtual", "fd": False, "node_id": 24}, "node_id")):
        with pytest.raises(ConfigError, match=rf"key '{key}'"):
            transport_from_config(can_section(**bad), "controller", 1, 1)


def test_python_cans_own_configuration_is_honoured(monkeypatch, tmp_path: Path):
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-the-environment")
    tr = transport_from_config(can_section(), "controller", 1, 1)
    assert (tr.interface, tr.channel) == ("virtual", "from-the-environment")
    monkeypatch.delenv("CAN_INTERFACE")
    monkeypatch.delenv("CAN_CHANNEL")
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.canrc either
    if not Path("/etc/can.conf").exists():
        tr = transport_from_config(can_section(), "controller", 1, 1)
        assert (tr.interface, tr.channel, tr.fd) == ("socketcan", "can0", True)  # told nothing anywhere


def test_a_classic_can_sil_equals_eval():
    from neuroctl.runtime.plant_spec import load_plant_spec
    from neuroctl.sim_bridge.closed_loop import run_closed_loop, setpoint_schedule
    from neuroctl.sim_bridge.plant import Plant
    from neuroctl.sim_bridge.sil import LinkOptions, run_sil
    from neuroctl.trainer.controllers import make_controller

    spec = load_plant_spec("siso")
    model = Path(__file__).parents[1] / "exported_models/siso_ddpg.onnx"
    sil = run_sil(spec, "siso", model, "can", [[5.0]], 120, None, None, link=LinkOptions(can_fd=False))
    ref = run_closed_loop(Plant(spec), make_controller(str(model), spec), setpoint_schedule([5.0], 120, 1))
    traj = sil.trajectories[0]
    assert traj.y.tobytes() == ref.y.tobytes() and traj.u.tobytes() == ref.u.tobytes()
    # (Under load the gateway may publish a y again; the controller rejects the repeat as such, so
    # only lost frames, never repeats, would mean the classic profile dropped something.)
    assert sil.report["transport"]["lost"] == 0
