"""Demonstration sources that need more than the simulator.

``scripted`` demos are generated offline by :mod:`tsdpipe.scripted`; the sources here fetch
published datasets and import them into the pipeline's demo-file layout
(:mod:`tsdcore.robomimic_io`), validated by :mod:`tsdcore.validate`.

* :mod:`tsdpipe.sources.robomimic` -- Robomimic PH (proficient-human) low-dim datasets.
"""

from tsdpipe.sources.robomimic import fetch_robomimic, import_robomimic

__all__ = ["fetch_robomimic", "import_robomimic"]
