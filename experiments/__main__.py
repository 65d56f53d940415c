"""python -m experiments: the command line (see ``--help``)."""

from __future__ import annotations

import os
import sys


def main(argv: list[str] | None = None) -> int:
    from experiments.cli import main as cli_main

    return cli_main(argv)


if __name__ == "__main__":
    code = main()
    if code == 130:  # interrupted, and already handled (run directory renamed, sweep workers stopped):
        # skip the interpreter's teardown, whose garbage collection alone took 1.1 s with dask loaded.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)
