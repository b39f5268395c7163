"""``python -m tsdpipe.reports``: the CLI of :mod:`tsdpipe.reports.cli`."""

from tsdcore.cli_util import run_cli
from tsdpipe.reports.cli import main

raise SystemExit(run_cli(main))
