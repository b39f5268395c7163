# Training on a GPU node; everything else as profiles/slurm. Give it after that profile:
#   snakemake --profile profiles/slurm --profile profiles/slurm-gpu all --configfile configs/paper.yaml \
#     --config policy='{params: {device: cuda}}'
# (`device: cuda` fails a job that got no GPU instead of silently training on the CPU, and gives
# GPU-trained policies their own cache entries.) The venv needs a CUDA build of torch.
# profiles/slurm sets no set-resources, so this file adds to it rather than replacing anything.
set-resources:
  train_policy:
    gpu: 1                 # sbatch --gpus=1; with `gpu_model: a100` it becomes --gpus=a100:1
    slurm_partition: gpu   # your cluster's GPU partition
    runtime: 720           # minutes; the rule's 120 fit CPU-sized training, raise for {preset: paper}
    mem_mb: 16000
