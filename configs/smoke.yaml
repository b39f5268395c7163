# Reduced configuration for CI: the whole pipeline end to end in a few minutes.
tasks: [lift]
results_dir: results/smoke
figures_dir: figures/smoke

demos:
  source: scripted
  n_demos: 6
  seed: 0

datasets:
  names: [A3, B2, B1]
