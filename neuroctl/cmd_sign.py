"""neuroctl sign: vouch for a model (its ONNX bytes and its manifest together) with a signing key."""

from __future__ import annotations

import argparse

HELP = "sign models (ONNX bytes + canonical manifest) with an Ed25519 key, or verify their signatures"
DESCRIPTION = """\
Sign each MODEL.onnx together with its manifest (MODEL.manifest.json) with an Ed25519 private key
made by 'neuroctl keygen --signing'.  The signature goes to MODEL.sig.json beside them; it covers
the sha256 of the ONNX bytes and the canonical form of the manifest (docs/manifest.md,
"Signature"), so any change to either file, or a manifest moved to another model, breaks it.

A deploy file with a trust section runs only models signed by one of its keys:

  trust:
    public_keys: [keys/neuroctl.pub]

The manifest is validated and its sha256 checked against the ONNX file before signing: a
signature only ever vouches for a model the runtime would load.  --verify PUB checks existing
signatures instead (exit 2 and one line for the first one that fails).

examples:
  neuroctl keygen --signing keys/
  neuroctl sign exported_models/siso_ddpg.onnx --key keys/neuroctl.key
  neuroctl sign exported_models/*.onnx --key keys/neuroctl.key --signer "plant7 controls team"
  neuroctl sign exported_models/*.onnx --verify examples/keys/neuroctl-demo.pub
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("models", nargs="+", metavar="MODEL.onnx", help="models to sign (their manifests beside them)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--key", metavar="KEY", help="the Ed25519 private key (PEM) to sign with")
    g.add_argument("--verify", metavar="PUB", help="verify existing signatures against this public key instead")
    p.add_argument("--signer", default="", help="who signs, recorded in the signature file (default: the key's name)")


def main(args: argparse.Namespace) -> int:
    from neuroctl.console import say
    from neuroctl.runtime.manifest import load_manifest, verify_model_file
    from neuroctl.runtime.trust import load_public_key, sign_model, verify_model

    if args.verify:
        pub = load_public_key(args.verify)
        for model in args.models:
            manifest = load_manifest(model)
            sig = verify_model(manifest, verify_model_file(manifest), [pub])
            print(f"ok  {model}  signed by {sig.signer or '?'} (key {sig.key_id})")
        return 0
    for model in args.models:
        out = sign_model(model, args.key, signer=args.signer)
        say(args, f"signed  {model}  ->  {out}")  # a file written: a message, like every "wrote"
    return 0
