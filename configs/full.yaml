# Everything the default run builds, with a policy for every dataset: the ablations
# (B2_no_agile, B2_no_precise) and the expansion datasets (A3_expand_salient, A3_expand_full) too.
# config.yaml is read first; this file only widens its policy.datasets.
#   make all CONFIG=configs/full.yaml        (docs/results.md, "Cost")
policy:
  datasets: null
