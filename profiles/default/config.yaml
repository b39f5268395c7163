# Read by Snakemake automatically when run from the repository root.
# jobs, not cores: Snakemake 9 given both (cores here, -j on the command line) runs up to `jobs`
# jobs at once whatever their threads, so a 2-thread evaluation beside a training oversubscribed
# the cores. `jobs: 2` alone limits the threads of the jobs running to 2, as -j N does to N.
jobs: 2
# The between-workflow cache for every rule marked `cache: True`, named: an empty list would mean
# the same locally, but Snakemake drops an empty --cache from the commands of cluster jobs.
cache: [demos, demo_images, replay_check, tsd_detect, tsd_figures, tsd_convergence, full_dataset, dataset, expansion_datasets,
  train_policy, evaluate_policy, recording_saliency, recording_figures, recording_convergence, recording_full_dataset,
  recording_dataset]
printshellcmds: true
rerun-incomplete: true
show-failed-logs: true
