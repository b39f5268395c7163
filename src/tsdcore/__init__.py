"""The bottom layer: file formats, hashes, parsers and simulator access.

Used by the detector library (``tsd``), the policy package (``policy``) and the pipeline stages
(``tsdpipe``); it imports none of them.
"""
