"""``gsp-drake lcm-key FILE``: a new key for the LCM link
(``gsp_drake.hardware.auth.write_key``)."""

import argparse

from gsp_drake.cli.common import Subparsers, finish
from gsp_drake.errors import refusing


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``lcm-key`` to the CLI's sub-commands."""
    parser = sub.add_parser("lcm-key", help="write a new key for the LCM link (32 random bytes "
                            "as 64 hex characters, mode 0600)")
    parser.add_argument("file", metavar="FILE", help="the key file to create (not overwritten)")
    return finish(parser, run)


def run(args: argparse.Namespace) -> int:
    """Writes the key and says where."""
    from gsp_drake.hardware.auth import write_key

    with refusing():
        path = write_key(args.file)
    print(f"wrote a new key to {path} (mode 0600): give it to both programs, --key {path}")
    return 0
