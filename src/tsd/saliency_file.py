"""The saliency file format now lives in :mod:`tsdpipe.saliency_file` (a reader of masks need not
import the detector); this name stays importable for existing callers."""

from tsdpipe.saliency_file import FORMAT, PER_DEMO, REFERENCE_CURVES, read_arm, read_masks, write_saliency

__all__ = ["FORMAT", "PER_DEMO", "REFERENCE_CURVES", "read_arm", "read_masks", "write_saliency"]
