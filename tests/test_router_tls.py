"""neuroctl router with mutual TLS and access control, on loopback, certificates made here.

Three roles, one certificate each from a CA made in the test: the controller may put u and status,
the plant gateway y, the operator setpoint.  A client with a valid certificate for another role
(the operator) and a client whose certificate is from another CA are both refused their put.
"""

import datetime
import json
import subprocess
import sys
import time

import pytest
from neuroctl.runtime import wire
from neuroctl.runtime.transport.errors import TransportOpenError
from neuroctl.runtime.transport.zenoh_transport import ZenohTransport
from transport_helpers import free_endpoint, until

x509 = pytest.importorskip("cryptography.x509")
from cryptography.hazmat.primitives import hashes, serialization  # noqa: E402
from cryptography.hazmat.primitives.asymmetric import ec  # noqa: E402
from cryptography.x509.oid import NameOID  # noqa: E402

PREFIX = "plant/line1"


def _name(cn: str):
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write_key(path, key) -> None:
    path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                       serialization.NoEncryption()))


def make_ca(tmp, name: str):
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(_name(name)).issuer_name(_name(name))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
            .sign(key, hashes.SHA256()))
    (tmp / f"{name}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return key, cert


def issue(tmp, ca, cn: str) -> tuple[str, str]:
    """A certificate for ``cn`` (also valid for localhost / 127.0.0.1), signed by ``ca``."""
    import ipaddress

    ca_key, ca_cert = ca
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.timezone.utc)
    san = x509.SubjectAlternativeName([x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))])
    cert = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(ca_cert.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(san, critical=False).sign(ca_key, hashes.SHA256()))
    cert_path, key_path = tmp / f"{cn}.crt", tmp / f"{cn}.key"
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _write_key(key_path, key)
    return str(cert_path), str(key_path)


def acl(prefix: str) -> dict:
    """docs/deploy.md's access control: who may put what into the router; everything else is denied.

    The router checks a put where it comes in (ingress, per sender's certificate) and again where
    it goes out (egress): delivery and subscriptions are allowed to every authenticated role.
    """
    def put(rid, keys):
        return {"id": rid, "messages": ["put"], "flows": ["ingress"], "permission": "allow",
                "key_exprs": [f"{prefix}/{k}" for k in keys]}
    return {
        "enabled": True, "default_permission": "deny",
        "rules": [put("put-u-status", ["u", "status"]), put("put-y", ["y"]), put("put-setpoint", ["setpoint"]),
                  {"id": "deliver", "messages": ["put", "declare_subscriber"], "flows": ["egress"],
                   "permission": "allow", "key_exprs": [f"{prefix}/**"]},
                  {"id": "subscribe", "messages": ["declare_subscriber"], "flows": ["ingress"],
                   "permission": "allow", "key_exprs": [f"{prefix}/**"]}],
        "subjects": [{"id": "controller", "cert_common_names": ["controller"]},
                     {"id": "plant", "cert_common_names": ["plant-gateway"]},
                     {"id": "operator", "cert_common_names": ["operator"]}],
        "policies": [{"rules": ["put-u-status", "deliver", "subscribe"], "subjects": ["controller"]},
                     {"rules": ["put-y", "deliver", "subscribe"], "subjects": ["plant"]},
                     {"rules": ["put-setpoint", "deliver", "subscribe"], "subjects": ["operator"]}],
    }


def client_config(tmp, name: str, ca_pem, cert_key) -> str:
    cert, key = cert_key
    cfg = {"transport": {"link": {"tls": {"root_ca_certificate": str(ca_pem), "connect_certificate": cert,
                                          "connect_private_key": key, "enable_mtls": True}}}}
    path = tmp / f"{name}.json5"
    path.write_text(json.dumps(cfg))
    return str(path)


@pytest.fixture
def router(tmp_path):
    ca = make_ca(tmp_path, "site-ca")
    rcert, rkey = issue(tmp_path, ca, "router")
    cfg = {"transport": {"link": {"tls": {"root_ca_certificate": str(tmp_path / "site-ca.pem"),
                                          "listen_certificate": rcert, "listen_private_key": rkey,
                                          "enable_mtls": True}}},
           "access_control": acl(PREFIX)}
    (tmp_path / "router.json5").write_text(json.dumps(cfg))
    ep = free_endpoint().replace("tcp/", "tls/")
    proc = subprocess.Popen([sys.executable, "-m", "neuroctl", "router", "--listen", ep, "--config",
                             str(tmp_path / "router.json5")], stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()
        assert "listening on" in line, line + proc.stderr.read()
        yield tmp_path, ca, ep
    finally:
        proc.terminate()
        proc.wait(10)


def party(tmp, ca, role: str, cn: str, ep: str, ca_pem=None) -> ZenohTransport:
    cfg = client_config(tmp, cn, ca_pem or tmp / "site-ca.pem", issue(tmp, ca, cn))
    return ZenohTransport(role, PREFIX, 1, 1, mode="client", connect=[ep], config_file=cfg)


def test_mutual_tls_and_access_control_deliver_only_what_a_role_may_put(router):
    tmp, ca, ep = router
    ctrl = party(tmp, ca, "controller", "controller", ep)
    plant = party(tmp, ca, "plant", "plant-gateway", ep)
    ctrl.open()
    plant.open()
    try:
        # The plant gateway's y and the controller's u go through the router.
        got = until(lambda: (plant.send("y", 0, 0.0, [1.0]), ctrl.recv(0.2))[1], 20, "y through the TLS router")
        assert got.values.tolist() == [1.0]
        until(lambda: (ctrl.send("u", 0, 0.0, [7.0]), plant.recv(0.2))[1], 20, "u through the TLS router")
        # The operator holds a valid certificate, but may put only set points: its forged u is not delivered.
        op = party(tmp, ca, "operator", "operator", ep)
        op.open()
        sp = until(lambda: (op.send("setpoint", 0, 0.0, [2.0]), ctrl.recv(0.2))[1], 20, "the operator's set point")
        assert sp.kind == "setpoint"                  # connected, and allowed its own key ...
        raw = op._session.declare_publisher(f"{PREFIX}/u")
        for seq in range(1, 30):
            raw.put(wire.encode("u", seq, 0.0, [100.0], stream=0xBAD, counter=seq))
            time.sleep(0.01)
        assert plant.recv(1.0) is None and plant.counters.received == 1
        ctrl.send("u", 1, 1.0, [8.0])                 # the controller still gets through
        assert plant.recv(5.0).values.tolist() == [8.0]
        op.close()
        # A client whose certificate another CA signed does not even get a session.
        other = make_ca(tmp, "other-ca")
        intruder = party(tmp, other, "operator", "intruder", ep, ca_pem=tmp / "site-ca.pem")
        intruder.connect_timeout_s = 1.0  # a refused handshake looks like no router: retried, then given up
        with pytest.raises(TransportOpenError, match="no Zenoh router answered"):
            intruder.open()
    finally:
        plant.close()
        ctrl.close()
