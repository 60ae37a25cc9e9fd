"""The ``neuroctl`` command: one subcommand per job, each importing only what it needs.

Each ``neuroctl/cmd_*.py`` module imports nothing heavy at module level and provides
``HELP`` (one line), ``DESCRIPTION`` (the --help text), ``add_arguments(parser)`` and
``main(args) -> int``.  So ``neuroctl run --help`` works on an edge device without torch or scipy.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys

from neuroctl.console import add_quiet_argument
from neuroctl.runtime.yamlconf import UserError

# (subcommand, module) in the order --help lists them.
COMMANDS = [
    ("plants", "neuroctl.cmd_plants"),
    ("models", "neuroctl.cmd_models"),
    ("mpc-data", "neuroctl.cmd_mpc_data"),
    ("train", "neuroctl.cmd_train"),
    ("eval", "neuroctl.cmd_eval"),
    ("sil", "neuroctl.cmd_sil"),
    ("sim", "neuroctl.cmd_sim"),
    ("certify", "neuroctl.cmd_certify"),
    ("run", "neuroctl.cmd_run"),
    ("setpoint", "neuroctl.cmd_setpoint"),
    ("keygen", "neuroctl.cmd_keygen"),
    ("sign", "neuroctl.cmd_sign"),
    ("router", "neuroctl.cmd_router"),
    ("monitor", "neuroctl.cmd_monitor"),
    ("suite", "neuroctl.cmd_suite"),
    ("bench", "neuroctl.cmd_bench"),
]

EPILOG = """\
typical workflow:
  neuroctl plants                                      what plants exist
  neuroctl models                                      the shipped models and deploy examples
  neuroctl mpc-data --plant paper_machine --profile jump --samples 100000 --out data/pm_jump.npz
  neuroctl train imitation --arch lstmsnn --plant paper_machine --data data/pm_*.npz \\
      --out exported_models/paper_machine_lstmsnn.onnx
  neuroctl eval --plant paper_machine --model exported_models/paper_machine_lstmsnn.onnx --setpoint 2 5 10
  neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx --transport zenoh --setpoint 5
  neuroctl certify --plant siso --model exported_models/siso_ddpg.onnx --workers 2
  neuroctl run --config deploy.yaml                    the edge runtime (needs the certificate)
  neuroctl monitor --config deploy.yaml                live trends and set points in a browser

'neuroctl COMMAND --help' explains each command.
"""


def add_command_parsers(sub, entries: list[tuple[str, str]], module_attr: str) -> None:
    """One sub-parser per (name, module) entry; the module is stored in ``args.<module_attr>``.

    A command module missing from this build is skipped; any other import error is raised.
    """
    for name, module_name in entries:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                continue
            raise
        p = sub.add_parser(
            name, help=module.HELP, description=getattr(module, "DESCRIPTION", module.HELP),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(p)
        if not hasattr(module, "ALGORITHMS"):  # a dispatcher's sub-commands carry their own
            add_quiet_argument(p)
        p.set_defaults(**{module_attr: module})


def version() -> str:
    """The installed distribution's version (a source tree that was never installed says so)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("neuroctl")
    except PackageNotFoundError:
        return "0+source (not installed)"


class Parser(argparse.ArgumentParser):
    """argparse, except that a number or a comma tuple of numbers starting with '-' is a value.

    argparse takes ``-1.5`` for a value but ``-1.5,0.5`` for an unknown option, so a MIMO set
    point below zero could not be given (``--setpoint 2,-1 -1.5,0.5``).  Sub-parsers inherit it.
    """

    _NUMBERS = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?(,[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)*$")

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = self._NUMBERS


class _VersionAction(argparse.Action):
    """``--version``, read from the installed distribution only when asked (a metadata scan costs
    ~0.1 s, which every ``neuroctl run`` would pay at start otherwise)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None) -> None:
        super().__init__(option_strings, dest=dest, default=default, nargs=0,
                         help=help or "show the version and exit")

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(f"neuroctl {version()}")  # on stdout, as argparse's own version action does
        parser.exit()


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The whole command line, or with ``command`` only that sub-command's parser.

    Building one sub-command's parser imports only its module: ``neuroctl run`` starts without
    importing what ``bench``, ``train`` or ``monitor`` need for their options (a SIL run and a
    service restart wait for that start-up).
    """
    parser = Parser(
        prog="neuroctl",
        description="Learned process controllers: train on a workstation, deploy an ONNX model to the edge.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    entries = [entry for entry in COMMANDS if entry[0] == command] if command else COMMANDS
    add_command_parsers(sub, entries or COMMANDS, "_module")
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # 'neuroctl run ...': only run's parser; anything else ('--help', a typo) gets the full one.
    parser = build_parser(argv[0] if argv and argv[0] in dict(COMMANDS) else None)
    args = parser.parse_args(argv)
    if not getattr(args, "_module", None):
        parser.print_help()
        return 2
    if getattr(args, "log_level", None):
        from neuroctl.runtime.log import setup_logging

        setup_logging(args.log_level, args.log_format)
    try:
        return int(args._module.main(args) or 0)
    except UserError as exc:
        code = getattr(exc, "exit_code", 2)
        what = "error" if code == 2 else "not ready"
        one_line = str(exc).replace("\n", "\\n")
        print(f"neuroctl {args.command}: {what}: {one_line}", file=sys.stderr)
        return code
    except KeyboardInterrupt:
        print(f"neuroctl {args.command}: interrupted", file=sys.stderr)
        return 130
    except ModuleNotFoundError as exc:
        extra = {"torch": "train", "osqp": "train", "gymnasium": "train", "scipy": "sim", "control": "sim",
                 "onnxruntime": "runtime", "zenoh": "runtime", "can": "runtime", "cantools": "runtime",
                 "matplotlib": "sim", "tqdm": "train", "cryptography": "runtime",
                 "aiohttp": "monitor", "ray": "cluster"}.get((exc.name or "").split(".")[0])
        if extra is None:
            raise
        print(f"neuroctl {args.command}: error: this command needs '{exc.name}', which is not installed; "
              f"install it with: pip install 'neuroctl[{extra}]'", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
