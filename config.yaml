# Default configuration: `snakemake -j2 all` (or `make all`). Every key is documented, with its
# default, in schemas/config.schema.yaml; the run stops before any job on an unknown key or a bad value.
# Lift and Can fit the CPU budget (1 h 45 min on 2 cores; README, "Cost"). Square runs too, but
# at 2000 steps its policies succeed 0-2% of the time for about an extra hour:
# --config 'tasks=[lift,can,square]'.
tasks: [lift, can]

demos:
  source: scripted        # offline; `robomimic` downloads the Robomimic PH low-dim files
  n_demos: 100
  seed: 0

# TSD, datasets and policy sections take their defaults from the schema; see
# schemas/config.schema.yaml. Training is the pipeline's main cost on a CPU:
# 2000 steps of the default CPU policy take about 6 minutes on one core. Measured on
# 100 scripted demos (B3, 50 episodes): Lift 96% at 2000 steps; Can 16% at 2000 and
# 86% at 8000 steps; Square 0% at 2000 and 12% at 8000. Raise train_steps for Can and Square when the
# CPU budget allows (about 4x the training time).
policy:
  seeds: [0]
  params: {train_steps: 2000}
  episodes: 50
