# Stage 1: demonstrations per task, in Robomimic's HDF5 layout, from the scripted expert
# (offline default) or downloaded Robomimic PH files.

DEMO_CODE = code_digest("tsdpipe.demos")


if config["demos"]["source"] == "scripted":

    rule demos:
        """Successful demos of the robosuite scripted expert."""
        output:
            demos=result("{task}", "demos.hdf5"),
            digest=result("{task}", "demos.hdf5.sha256"),
            stats=result("{task}", "demos.json"),
        log:
            log_path("{task}", "demos.log"),
        cache: True
        conda:
            "../envs/pipeline.yaml"
        threads: 1
        resources:
            mem_mb=2000,
            runtime=120,
        params:
            task="{task}",  # the cache key hashes params, not wildcards
            n_demos=lookup(dpath="demos/n_demos", within=config),
            seed=lookup(dpath="demos/seed", within=config),
            code=DEMO_CODE,
        shell:
            "python -m tsdpipe.demos scripted --task {params.task} --n-demos {params.n_demos}"
            " --seed {params.seed} --out {output.demos} --stats {output.stats} 2> {log}"

else:

    rule demos:
        """Robomimic PH low-dim demos: downloaded (verified against the lock file), imported."""
        output:
            demos=result("{task}", "demos.hdf5"),
            digest=result("{task}", "demos.hdf5.sha256"),
            stats=result("{task}", "demos.json"),
        log:
            log_path("{task}", "demos.log"),
        cache: True
        conda:
            "../envs/pipeline.yaml"
        threads: 1
        resources:
            mem_mb=4000,
            runtime=60,
        params:
            task="{task}",
            version=lookup(dpath="demos/robomimic/version", within=config),
            base_url=(
                f"--base-url {config['demos']['robomimic']['base_url']}"
                if config["demos"]["robomimic"]["base_url"]
                else ""
            ),
            data_dir=lookup(dpath="demos/robomimic/data_dir", within=config),
            code=DEMO_CODE,
        shell:
            "python -m tsdpipe.demos robomimic --task {params.task} --version {params.version}"
            " --data-dir {params.data_dir} {params.base_url}"
            " --out {output.demos} --stats {output.stats} 2> {log}"


rule replay_check:
    """Share of demos whose recorded actions replay to success from their initial state."""
    input:
        demos=rules.demos.output.demos,
    output:
        replay=result("{task}", "replay.json"),
    log:
        log_path("{task}", "replay.log"),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    params:
        task="{task}",
        n_demos=lookup(dpath="demos/replay_demos", within=config),
        code=DEMO_CODE,
    shell:
        "python -m tsdpipe.demos replay {input.demos} --n-demos {params.n_demos} --out {output.replay} 2> {log}"
