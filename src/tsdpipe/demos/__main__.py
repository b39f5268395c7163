"""``python -m tsdpipe.demos``: the CLI of :mod:`tsdpipe.demos.cli`."""

from tsdcore.cli_util import run_cli
from tsdpipe.demos.cli import main

raise SystemExit(run_cli(main))
