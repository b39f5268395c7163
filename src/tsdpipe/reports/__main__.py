"""``python -m tsdpipe.reports``: the CLI of :mod:`tsdpipe.reports.tables`."""

from tsdcore.cli_util import run_cli
from tsdpipe.reports.tables import main

raise SystemExit(run_cli(main))
