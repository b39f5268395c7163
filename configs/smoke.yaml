# Reduced configuration for CI: the whole pipeline end to end in a few minutes.
tasks: [lift]
results_dir: results/smoke
figures_dir: figures/smoke

demos:
  source: scripted
  n_demos: 6
  seed: 0

datasets:
  names: [A3, B2, B1, A3_expand_salient, A3_expand_full]

policy:
  datasets: null                                  # a policy for each of its datasets
  seeds: [0]
  seeds_by_dataset: {B1: [0], B2: [0], B3: [0]}   # config.yaml's three seeds, cut to one
  params: {train_steps: 40, batch_size: 32, checkpoint_every: 20, down_dims: [16, 32], log_every: 10}
  episodes: 2
  eval_workers: 1
  eval_max_steps: 60                              # untrained policies fail anyway: end their episodes early
