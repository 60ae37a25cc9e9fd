"""Fuzz the deploy-file loader: N mutated copies of the shipped example through `neuroctl run --check`.

Each mutant is the example deploy file (examples/deploy_siso_zenoh.yaml, its model and key paths
made absolute) changed by a few random edits: characters deleted, inserted or replaced, lines
duplicated, swapped or re-indented, a value replaced by a hostile one (a 400-digit integer,
1e999, .nan, deep nesting, an alias bomb, a duplicate key).  Every mutant goes through the real
CLI entry point in this process (``neuroctl.cli.main``), and each must end in exit 0 (the edit
left a valid file) or exit 2 with exactly one line on stderr.  Anything else, an exception
escaping ``main`` or another exit status, is a failure and is printed.

    python bench/fuzz_deploy.py --count 10000 --seed 0     # the figure in docs/deploy.md
    python bench/fuzz_deploy.py --count 50                 # what the test suite runs
"""

from __future__ import annotations

import argparse
import contextlib
import io
import random
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "deploy_siso_zenoh.yaml"
HOSTILE = [
    "9" * 400, "-" + "1" * 401, "1e999", ".nan", "-.inf", "[" * 3000, "{a: " * 200, "*undefined",
    "&a [1, 2]", "!!python/object:os.system ''", "0x" + "f" * 300, "~", "''", "[[[[1]]]]", "{}", "[]",
    "true", "1_000_000", "0o777", "2001-12-14", "? complex key", "|\n  block", "\t", "\x00", "\ufeff",
]
BOMB = 'lol: &a ["x","x","x","x","x","x","x","x","x"]\n' + "".join(
    f"l{i}: &{c} [{','.join(['*' + p] * 9)}]\n" for i, (p, c) in enumerate(zip("abcdefgh", "bcdefghi")))
ALPHABET = "[]{}:,-&*!|>'\"\n #0123456789.eE+abcxyz_"


def base_text() -> str:
    text = EXAMPLE.read_text()
    text = text.replace("../exported_models/siso_ddpg.onnx", str(ROOT / "exported_models/siso_ddpg.onnx"))
    return text.replace("keys/neuroctl-demo.pub", str(ROOT / "examples/keys/neuroctl-demo.pub"))


def mutate(text: str, rng: random.Random) -> str:
    for _ in range(rng.randint(1, 4)):
        lines = text.split("\n")
        op = rng.randrange(9)
        i = rng.randrange(len(text) + 1)
        if op == 0:
            text = text[:i] + text[i + rng.randint(1, 20):]
        elif op == 1:
            text = text[:i] + "".join(rng.choice(ALPHABET) for _ in range(rng.randint(1, 6))) + text[i:]
        elif op == 2:
            j = rng.randrange(len(lines))
            lines.insert(j, lines[rng.randrange(len(lines))])
            text = "\n".join(lines)
        elif op == 3:
            a, b = rng.randrange(len(lines)), rng.randrange(len(lines))
            lines[a], lines[b] = lines[b], lines[a]
            text = "\n".join(lines)
        elif op == 4:
            j = rng.randrange(len(lines))
            lines[j] = " " * rng.randint(0, 4) + lines[j].lstrip()
            text = "\n".join(lines)
        elif op in (5, 6):  # a value replaced by a hostile one
            j = rng.randrange(len(lines))
            if ":" in lines[j]:
                key = lines[j].split(":", 1)[0]
                lines[j] = f"{key}: {rng.choice(HOSTILE)}"
            text = "\n".join(lines)
        elif op == 7:
            text = BOMB + text if rng.random() < 0.3 else text + "\ninitial_u: [1.0]\n"
        else:
            j = rng.randrange(len(lines))
            lines[j] = lines[j].replace("[", "[" + rng.choice(HOSTILE) + ", ", 1)
            text = "\n".join(lines)
    return text


def run_check(path: Path) -> tuple[int | str, str]:
    from neuroctl.cli import main

    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["run", "--config", str(path), "--check"])
    except BaseException as exc:  # noqa: BLE001 - exactly what we are looking for
        return f"escaped {type(exc).__name__}: {exc}"[:300], err.getvalue()
    return code, err.getvalue()


def fuzz(count: int, seed: int = 0, progress: bool = False, start: int = 0) -> tuple[Counter, list[str]]:
    """Mutants ``start .. count-1`` of the sequence ``seed`` makes (the earlier ones are made, not run)."""
    rng = random.Random(seed)
    base = base_text()
    codes: Counter = Counter()
    failures: list[str] = []
    with tempfile.TemporaryDirectory(prefix="neuroctl-fuzz-") as tmp:
        path = Path(tmp) / "deploy.yaml"
        for n in range(count):
            text = mutate(base, rng)
            if n < start:
                continue
            path.write_bytes(text.encode("utf-8", "surrogatepass"))
            code, err = run_check(path)
            lines = err.strip().splitlines()
            ok = code == 0 or (code == 2 and len(lines) == 1 and "Traceback" not in err)
            codes[code if ok else "failure"] += 1
            if not ok:
                failures.append(f"mutant {n}: exit {code}, stderr {err[-300:]!r}")
                if progress:  # at once, so that a long run that is stopped still says what failed
                    print(failures[-1], flush=True)
                    (Path(tempfile.gettempdir()) / f"neuroctl-fuzz-fail-{seed}-{n}.yaml").write_text(text)
            if progress and (n + 1) % 1000 == 0:
                print(f"  {n + 1}/{count}: {dict(codes)}", file=sys.stderr, flush=True)
    return codes, failures


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--count", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--start", type=int, default=0, help="skip the first mutants (made, not run)")
    args = ap.parse_args()
    import logging

    logging.disable(logging.CRITICAL)  # the loader's own log lines are not what is measured
    start = time.perf_counter()
    codes, failures = fuzz(args.count, args.seed, progress=True, start=args.start)
    wall = time.perf_counter() - start
    print(f"mutants {args.start}..{args.count - 1} of seed {args.seed} in {wall:.0f} s: "
          f"exit 0 (still valid) {codes.get(0, 0)}, exit 2 with one line {codes.get(2, 0)}, "
          f"anything else {codes.get('failure', 0)}")
    for f in failures[:20]:
        print(f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
