"""``python -m tsdpipe.datasets``: the CLI of :mod:`tsdpipe.datasets.build`."""

from tsdcore.cli_util import run_cli
from tsdpipe.datasets.build import main

raise SystemExit(run_cli(main))
