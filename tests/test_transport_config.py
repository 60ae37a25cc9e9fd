"""The deploy file's transport section: defaults per role, every key checked, errors that teach."""

from pathlib import Path

import pytest
import yaml
from neuroctl.runtime.transport.can_transport import CanTransport
from neuroctl.runtime.transport.config import transport_from_config
from neuroctl.runtime.transport.zenoh_transport import ZenohTransport
from neuroctl.runtime.yamlconf import ConfigError, Section


def build(data: dict, role: str = "controller", n_u: int = 1, n_y: int = 1):
    return transport_from_config(Section(data, "deploy.yaml", "transport."), role, n_u, n_y)


def test_zenoh_defaults_put_the_controller_at_the_hub_on_loopback():
    ctrl = build({"kind": "zenoh"})
    assert isinstance(ctrl, ZenohTransport)
    assert (ctrl.prefix, ctrl.mode, ctrl.listen, ctrl.connect) == ("neuroctl", "peer", ["tcp/127.0.0.1:7447"], [])
    assert ctrl.multicast_scouting is False
    plant = build({"kind": "zenoh"}, role="plant")
    assert (plant.listen, plant.connect) == ([], ["tcp/127.0.0.1:7447"])


def test_zenoh_router_set_up_and_type_as_a_synonym_of_kind():
    t = build({"type": "zenoh", "prefix": "plant/line1", "mode": "client", "connect": "tcp/10.0.0.1:7447"},
              n_u=2, n_y=2)
    assert (t.prefix, t.mode, t.connect, t.listen, t.n_u) == ("plant/line1", "client", ["tcp/10.0.0.1:7447"], [], 2)


def test_can_keys():
    t = build({"kind": "can", "interface": "virtual", "channel": "vcan7", "node_id": 2, "bitrate": 500000,
               "data_bitrate": 2000000, "bitrate_switch": False}, n_u=2, n_y=2)
    assert isinstance(t, CanTransport)
    assert (t.interface, t.channel, t.node_id, t.bitrate, t.data_bitrate, t.bitrate_switch) == (
        "virtual", "vcan7", 2, 500000, 2000000, False)
    d = build({"kind": "can"})
    assert (d.interface, d.channel, d.node_id) == ("socketcan", "can0", 0)


@pytest.mark.parametrize("data, key, expected", [
    ({}, "transport.kind", "one of zenoh, can"),
    ({"kind": "mqtt"}, "transport.kind", "one of zenoh, can"),
    ({"kind": "zenoh", "type": "zenoh"}, "transport.type", "not both"),
    ({"kind": "zenoh", "endpoint": "tcp/1.2.3.4:7447"}, "transport.endpoint", "known keys: kind, prefix"),
    ({"kind": "zenoh", "prefix": "line/*"}, "transport.prefix", "no wildcards"),
    ({"kind": "zenoh", "prefix": "a//b"}, "transport.prefix", "no empty chunks"),
    ({"kind": "zenoh", "connect": ["127.0.0.1:7447"]}, "transport.connect", "<protocol>/<address>"),
    ({"kind": "zenoh", "listen": 7447}, "transport.listen", "a list of Zenoh endpoints"),
    ({"kind": "zenoh", "mode": "router"}, "transport.mode", "one of peer, client"),
    ({"kind": "zenoh", "mode": "client", "connect": []}, "transport.connect", "at least one router endpoint"),
    ({"kind": "zenoh", "mode": "client", "connect": ["tcp/a:1"], "listen": ["tcp/b:1"]}, "transport.listen",
     "no listen endpoints in mode 'client'"),
    ({"kind": "zenoh", "listen": [], "connect": []}, "transport.listen", "at least one listen or connect"),
    ({"kind": "zenoh", "multicast_scouting": "no"}, "transport.multicast_scouting", "true or false"),
    ({"kind": "can", "interface": "pcna"}, "transport.interface", "a python-can interface: "),
    ({"kind": "can", "node_id": 64}, "transport.node_id", "0..63"),
    ({"kind": "can", "node_id": -1}, "transport.node_id", ">= 0"),
    ({"kind": "can", "bitrate": "fast"}, "transport.bitrate", "an integer"),
    ({"kind": "can", "prefix": "x"}, "transport.prefix", "known keys: kind, interface"),
])
def test_every_mistake_names_file_key_value_and_expectation(data, key, expected):
    with pytest.raises(ConfigError) as exc:
        build(data)
    assert exc.value.file == "deploy.yaml" and exc.value.key == key
    assert expected in exc.value.expected, exc.value


def test_can_refuses_a_loop_wider_than_a_frame():
    with pytest.raises(ConfigError, match="at most 5 inputs and outputs"):
        build({"kind": "can"}, n_u=6, n_y=6)


@pytest.mark.parametrize("example", ["deploy_siso_zenoh.yaml", "deploy_siso_can.yaml"])
def test_the_shipped_examples_transport_sections_build(example):
    data = yaml.safe_load((Path(__file__).parents[1] / "examples" / example).read_text())
    t = build(data["transport"])
    assert t.role == "controller"


def test_link_key_and_zenoh_config_are_read_relative_to_the_deploy_file(tmp_path):
    import os

    from neuroctl.runtime.yamlconf import UserError

    key = tmp_path / "link.key"
    key.write_bytes(os.urandom(32))
    key.chmod(0o600)
    (tmp_path / "zenoh.json5").write_text("{ transport: { link: { tls: { enable_mtls: true } } } }")
    deploy = str(tmp_path / "deploy.yaml")
    t = transport_from_config(Section({"kind": "zenoh", "auth": {"key_file": "link.key"},
                                       "zenoh_config": "zenoh.json5"}, deploy, "transport."), "controller", 1, 1)
    assert t.key == key.read_bytes() and t.config_file == str(tmp_path / "zenoh.json5")
    c = transport_from_config(Section({"kind": "can", "auth": {"key_file": str(key)}}, deploy, "transport."),
                              "plant", 3, 3)
    assert c.key == key.read_bytes() and c.capacity == 3
    with pytest.raises(ConfigError, match="at most 3 inputs and outputs for CAN with a link key"):
        transport_from_config(Section({"kind": "can", "auth": {"key_file": str(key)}}, deploy, "transport."),
                              "plant", 2, 4)
    key.chmod(0o644)
    with pytest.raises(UserError, match="lets other users read the key"):
        transport_from_config(Section({"kind": "zenoh", "auth": {"key_file": "link.key"}}, deploy, "transport."),
                              "controller", 1, 1)
    (tmp_path / "short.key").write_bytes(b"123")
    (tmp_path / "short.key").chmod(0o600)
    for name, why in (("short.key", "expected exactly 32 bytes"), ("none.key", "cannot read it")):
        with pytest.raises(UserError, match=why):
            transport_from_config(Section({"kind": "zenoh", "auth": {"key_file": name}}, deploy, "transport."),
                                  "controller", 1, 1)
    with pytest.raises(ConfigError, match="an existing Zenoh JSON5"):
        transport_from_config(Section({"kind": "zenoh", "zenoh_config": "nope.json5"}, deploy, "transport."),
                              "controller", 1, 1)
    with pytest.raises(ConfigError, match="unknown|key_fil"):
        transport_from_config(Section({"kind": "zenoh", "auth": {"key_fil": "x"}}, deploy, "transport."),
                              "controller", 1, 1)
