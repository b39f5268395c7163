# Read by Snakemake automatically when run from the repository root.
cores: 2
# The between-workflow cache for every rule marked `cache: True`, named: an empty list would mean
# the same locally, but Snakemake drops an empty --cache from the commands of cluster jobs.
cache: [demos, demo_images, replay_check, tsd_detect, tsd_figures, tsd_convergence, dataset, expansion_datasets, train_policy,
  evaluate_policy, recording_saliency, recording_figures, recording_convergence, recording_dataset]
printshellcmds: true
rerun-incomplete: true
show-failed-logs: true
