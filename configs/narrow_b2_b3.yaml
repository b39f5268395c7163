# The default run with twelve training seeds of B2 and B3 instead of three, so that the paired
# B2 - B3 interval narrows about twofold (issue 12 asks for +-8 pp on Can; three seeds give +-16).
# config.yaml is read first; this file only widens policy.seeds_by_dataset. The default run's
# trainings and evaluations are cache hits: it adds 18 trainings and evaluations per task
# (README, "Cost": about 4 CPU-hours for Can's, 1 for Lift's; projected from per-job times).
#   make all CONFIG=configs/narrow_b2_b3.yaml
policy:
  seeds_by_dataset:
    B1: [0, 1, 2]
    B2: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]
    B3: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]
