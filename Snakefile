# tsd-repro: rebuild the experiments of "Trajectory Saliency Detector for Robust Imitation
# Learning" (Zhao et al., 2026) from raw demonstrations. This file only includes the stages and
# names the targets; every step is a CLI (`python -m ...`) that also runs by hand.

import os


# Absolute, so that `snakemake -s <repo>/Snakefile -d <elsewhere>` finds the default config.
configfile: os.path.join(workflow.basedir, "config.yaml")


include: "rules/common.smk"
include: "rules/demos.smk"
include: "rules/tsd.smk"
include: "rules/datasets.smk"
include: "rules/policy.smk"
include: "rules/report.smk"
include: "rules/recordings.smk"


# Cheap summaries run where Snakemake runs, not as cluster jobs (each would wait for a status poll).
localrules:
    tsd_figures,
    recording_figures,
    recording_frames_table,
    frames_table,
    success_table,
    failures,
    summary,
    result_figures,
    manifest,


# Everything the configuration describes.
rule all:
    default_target: True
    input:
        demo_targets(),
        tsd_targets(),
        dataset_targets(),
        policy_targets(),
        report_targets(),
        recording_targets(),
