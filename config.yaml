# Default configuration: `snakemake -j2 all` (or `make all`). Every key is documented, with its
# default, in schemas/config.schema.yaml; the run stops before any job on an unknown key or a bad value.
# Lift and Can (README, "Cost"). Square runs too (--config 'tasks=[lift,can,square]'); it stays out
# of the default because the recipe study found it far from competent at this budget.
tasks: [lift, can]

demos:
  source: scripted        # offline; `robomimic` downloads the Robomimic PH low-dim files
  n_demos: 100
  seed: 0

# TSD and datasets sections take their defaults from the schema (schemas/config.schema.yaml), the
# policy recipe from PolicyConfig (src/policy/config.py; chosen by benchmarks/recipe_study.py,
# README "Recipe study"). Can needs longer training than Lift; B1, B2 and B3 get three training
# seeds each, so that comparisons.csv covers seed variation.
policy:
  tasks:
    can: {params: {train_steps: 10000}}
  seeds: [0]
  seeds_by_dataset: {B1: [0, 1, 2], B2: [0, 1, 2], B3: [0, 1, 2]}
  episodes: 50
