# Default configuration: `snakemake -j2 all` (or `make all`). Every key is documented, with its
# default, in schemas/config.schema.yaml; the run stops before any job on an unknown key or a bad value.
# Lift and Can (README, "Cost": projected about 2.5 h on 2 cores, not yet measured). Square runs
# too (--config 'tasks=[lift,can,square]'), but its best recipe reached 33% at 5.5 CPU-min.
tasks: [lift, can]

demos:
  source: scripted        # offline; `robomimic` downloads the Robomimic PH low-dim files
  n_demos: 100
  seed: 0

# TSD and datasets sections take their defaults from the schema (schemas/config.schema.yaml).
# Policy recipe from benchmarks/recipe_study.py (B3, 100 scripted demos, development evaluation
# seed 1000, 30 episodes per point): the 32/64/128 UNet predicting the clean action sequence
# ("sample") was the best per CPU-minute on Lift, Can and Square; Lift 97-100% at 1000 steps
# (1.1 CPU-min), Can 70% at 5000 and 77% at 10000 steps (11 CPU-min), Square 33% at 5000.
# B1, B2 and B3 get three training seeds each, so that comparisons.csv covers seed variation.
policy:
  params: {down_dims: [32, 64, 128], prediction_type: sample, train_steps: 1500}
  tasks:
    can: {params: {train_steps: 10000}}
  seeds: [0]
  seeds_by_dataset: {B1: [0, 1, 2], B2: [0, 1, 2], B3: [0, 1, 2]}
  episodes: 50
