"""The ``xembody`` command line: one entry point, one module per command group.

Each module in ``COMMAND_MODULES`` defines ``register(subparsers)``, which adds its
subcommands and sets ``func`` on their parsers. Modules import their heavy dependencies inside
the command functions, so ``xembody --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from xembody import __version__
from xembody.cli.extras import EXTRAS, missing_package_message
from xembody.config import ConfigError
from xembody.data.episode import DataError

COMMAND_MODULES = [
    "xembody.cli.data",
    "xembody.cli.sim",
    "xembody.cli.train",
    "xembody.cli.model",
    "xembody.cli.serve",
    "xembody.cli.eval",
    "xembody.cli.demo",
    "xembody.cli.study",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="xembody",
        description="Train and deploy one goal-conditioned policy across robot embodiments.",
    )
    parser.add_argument("--version", action="version", version=f"xembody {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    for noisy in ("matplotlib", "PIL", "h5py", "urllib3"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (DataError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except ModuleNotFoundError as exc:
        if exc.name not in EXTRAS:
            raise
        print(f"error: {missing_package_message(exc.name)}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
