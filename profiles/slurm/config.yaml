# Every job of the pipeline as a SLURM job (snakemake-executor-plugin-slurm, pinned in
# requirements.lock). Snakemake runs on the login node, submits with sbatch and polls sacct:
#   snakemake --profile profiles/slurm all --configfile configs/paper.yaml
# The clone (with .venv), results/ and the cache (SNAKEMAKE_OUTPUT_CACHE) must be on a
# filesystem the compute nodes share. profiles/default still applies as the workflow profile and
# wins on the keys it sets (cache, rerun-incomplete, ...); its `cores: 2` does not limit cluster
# jobs. The cache on SLURM, and training on a GPU node (add `--profile profiles/slurm-gpu`):
# README, "Running on a cluster (SLURM)".
executor: slurm
jobs: 100                # SLURM jobs pending or running at once
latency-wait: 60         # seconds an output may take to appear on the shared filesystem
retries: 1               # resubmit a failed job once (node failure, preemption)
default-resources:
  # Only for rules that do not declare their own: every expensive rule sets mem_mb and runtime
  # (rules/*.smk); these cover the tables, figures and the manifest.
  runtime: 30                          # minutes: sbatch -t
  mem_mb: max(2 * input.size_mb, 2000) # sbatch --mem
  cpus_per_task: threads               # sbatch --cpus-per-task: the rule's threads
  # Cluster specific, uncomment when needed (otherwise: the default partition, marked * by sinfo):
  # slurm_partition: compute
  # slurm_account: my_project
