# Stage 1: demonstrations per task, in Robomimic's HDF5 layout, from the scripted expert
# (offline default) or downloaded Robomimic PH files.

DEMOS = config["demos"]
DEMO_CODE = code_digest("tsdpipe.demos")


if DEMOS["source"] == "scripted":

    rule demos:
        """Successful demos of the robosuite scripted expert."""
        output:
            demos=result("{task}", "demos.hdf5"),
            digest=result("{task}", "demos.hdf5.sha256"),
            stats=result("{task}", "demos.json"),
        params:
            task="{task}",  # the cache key hashes params, not wildcards
            n_demos=DEMOS["n_demos"],
            seed=DEMOS["seed"],
            code=DEMO_CODE,
        log:
            log_path("{task}", "demos.log"),
        conda:
            "../envs/pipeline.yaml"
        cache: True
        threads: 1
        resources:
            mem_mb=2000,
            runtime=120,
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
        params:
            task="{task}",
            version=DEMOS["robomimic"]["version"],
            base_url=(
                f"--base-url {DEMOS['robomimic']['base_url']}"
                if DEMOS["robomimic"]["base_url"]
                else ""
            ),
            data_dir=DEMOS["robomimic"]["data_dir"],
            code=DEMO_CODE,
        log:
            log_path("{task}", "demos.log"),
        conda:
            "../envs/pipeline.yaml"
        cache: True
        threads: 1
        resources:
            mem_mb=4000,
            runtime=60,
        shell:
            "python -m tsdpipe.demos robomimic --task {params.task} --version {params.version}"
            " --data-dir {params.data_dir} {params.base_url}"
            " --out {output.demos} --stats {output.stats} 2> {log}"


rule replay_check:
    """Share of demos whose recorded actions replay to success from their initial state."""
    input:
        result("{task}", "demos.hdf5"),
    output:
        result("{task}", "replay.json"),
    params:
        task="{task}",
        n_demos=DEMOS["replay_demos"],
        code=DEMO_CODE,
    log:
        log_path("{task}", "replay.log"),
    conda:
        "../envs/pipeline.yaml"
    cache: True
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    shell:
        "python -m tsdpipe.demos replay {input} --n-demos {params.n_demos} --out {output} 2> {log}"
