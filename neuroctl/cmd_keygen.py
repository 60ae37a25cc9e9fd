"""neuroctl keygen: make the keys a deployment trusts (signing pairs and link keys)."""

from __future__ import annotations

import argparse

HELP = "make an Ed25519 signing key pair (--signing DIR) and/or a link key (--link FILE)"
DESCRIPTION = """\
Make the keys a deployment trusts.

--signing DIR writes an Ed25519 key pair: DIR/NAME.key, the private key (PEM PKCS#8, mode 0600;
keep it on the workstation that signs models) and DIR/NAME.pub, the public key (PEM; ship it to
the devices and list it under trust.public_keys in the deploy file).  `neuroctl sign` signs a
model with the private key; docs/deploy.md explains the trust section.

--link FILE writes 32 random bytes (mode 0600): the shared secret with which the runtime and the
plant gateway authenticate their frames (docs/protocol.md).  Copy the same file to both ends.

An existing key is never overwritten unless --force is given.

examples:
  neuroctl keygen --signing keys/                       keys/neuroctl.key + keys/neuroctl.pub
  neuroctl keygen --signing keys/ --name plant7-2026    keys/plant7-2026.key + .pub
  neuroctl keygen --link /etc/neuroctl/link.key         a link key for frame MACs
  neuroctl sign exported_models/siso_ddpg.onnx --key keys/neuroctl.key
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--signing", metavar="DIR", help="write an Ed25519 signing key pair into DIR")
    p.add_argument("--name", default="neuroctl", help="file name stem of the key pair (default: neuroctl)")
    p.add_argument("--link", metavar="FILE", help="write a 32-byte link key (mode 0600) to FILE")
    p.add_argument("--force", action="store_true", help="replace keys that already exist")


def main(args: argparse.Namespace) -> int:
    from neuroctl.runtime.trust import key_id, load_public_key, write_link_key, write_signing_pair
    from neuroctl.runtime.yamlconf import UserError

    if not args.signing and not args.link:
        raise UserError("nothing to make: give --signing DIR and/or --link FILE (see neuroctl keygen --help)")
    if args.signing:
        if not args.name or "/" in args.name:
            raise UserError(f"--name must be a plain file name stem, got {args.name!r}")
        key_path, pub_path = write_signing_pair(args.signing, args.name, force=args.force)
        print(f"signing key  {key_path} (private, mode 0600: keep it off the devices)")
        print(f"public key   {pub_path} (key id {key_id(load_public_key(pub_path))}: list it under "
              "trust.public_keys)")
    if args.link:
        path = write_link_key(args.link, force=args.force)
        print(f"link key     {path} (32 bytes, mode 0600: copy it to the runtime and the gateway)")
    return 0
