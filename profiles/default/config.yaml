# Read by Snakemake automatically when run from the repository root.
cores: 2
cache: []            # use the between-workflow cache for every rule marked `cache: True`
printshellcmds: true
rerun-incomplete: true
show-failed-logs: true
