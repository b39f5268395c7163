"""What the Snakefile itself runs at parse time: config checks, code digests and the run lock
(rules/common.smk). Standard library, yaml and jsonschema only."""
