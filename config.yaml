# Default configuration: `snakemake -j2 all` (or `make all`). Every key is documented, with its
# default, in src/tsdpipe/config.schema.yaml; the run stops before any job on an unknown key or a bad value.
# Lift and Can (docs/results.md, "Cost"). Square runs too (--config 'tasks=[lift,can,square]'); it stays out
# of the default because the recipe study found it far from competent at this budget.
tasks: [lift, can]

demos:
  source: scripted        # offline; `robomimic` downloads the Robomimic PH low-dim files
  n_demos: 100
  seed: 0

# TSD and datasets sections take their defaults from the schema (src/tsdpipe/config.schema.yaml), the
# policy recipe from PolicyConfig (src/policy/config.py; chosen by benchmarks/recipe_study.py,
# docs/studies.md, "Recipe study"). Can needs longer training than Lift; B1, B2 and B3 get three training
# seeds each, so that comparisons.csv covers seed variation.
# Policies for the A and B datasets (full, condensed, random): the comparisons B2-B3, B2-B1, A2-A3 and
# A2-A1. The ablations and the expansion datasets are built and counted, but trained only by
# configs/full.yaml (it does not fit the 3-hour budget of this run; docs/results.md, "Cost").
policy:
  datasets: [A1, A2, A3, B1, B2, B3]
  tasks:
    can: {params: {train_steps: 10000}}
    square: {params: {train_steps: 5000}}  # when asked for: the best Square point of the recipe study
    transport: {params: {train_steps: 20000}}  # when asked for: docs/studies.md, "Transport: a first policy"
  seeds: [0]
  seeds_by_dataset: {B1: [0, 1, 2], B2: [0, 1, 2], B3: [0, 1, 2]}
  episodes: 50
