# Default configuration: `snakemake -j2 all` (or `make all`). Every key is documented, with its
# default, in schemas/config.schema.yaml; the run stops before any job on an unknown key or a bad value.
tasks: [lift, can, square]

demos:
  source: scripted        # offline; `robomimic` downloads the Robomimic PH low-dim files
  n_demos: 100
  seed: 0
