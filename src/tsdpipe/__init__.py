"""The pipeline's stages, one subpackage per rules file.

``demos`` (rules/demos.smk)
    scripted experts, Robomimic downloads and their import.
``datasets`` (rules/datasets.smk)
    the registry of dataset names and build settings, frame selection, building, expansion.
``reports`` (rules/policy.smk, rules/report.smk)
    tables, paired comparisons, failure classes, figures.
``workflow`` (rules/common.smk)
    what the Snakefile runs at parse time: config checks, code digests, the run lock.

The detector (``tsd``) and the policy (``policy``) are separate packages; all three build on
``tsdcore`` (file formats, simulator, settings).
"""
