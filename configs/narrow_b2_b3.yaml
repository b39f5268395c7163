# The default run with twelve training seeds of B2 and B3 instead of three: the paired B2 - B3
# interval on Can narrowed from +-16 to +-10.7 pp (measured with the earlier Can expert; +-8 would
# take about 24 seeds x 150 episodes, docs/results.md, "Earlier runs"). config.yaml is read first; this file
# only widens policy.seeds_by_dataset. The default run's trainings and evaluations are cache hits:
# it adds 18 trainings and evaluations per task (docs/results.md, "Earlier runs": about 5.5 CPU-hours, 4.4 h on 2 cores).
#   make all CONFIG=configs/narrow_b2_b3.yaml
policy:
  seeds_by_dataset:
    B1: [0, 1, 2]
    B2: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]
    B3: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]
