# Stage 3: the paper's datasets per task (A/B x 1/2/3, ablations) and the frame-count table.

DATASET_CODE = code_digest(
    "src/tsdpipe/datasets.py", "src/tsdpipe/robomimic_io.py", "src/tsdpipe/download.py",
    "src/tsd/saliency_file.py", "src/tsdpipe/cli_util.py",
)


rule dataset:
    """One dataset of a task as a standalone Robomimic file, with its frame-count row."""
    input:
        unpack(dataset_inputs),
    output:
        data=result("{task}", "datasets", "{name}.hdf5"),
        row=result("{task}", "datasets", "{name}.json"),
    params:
        task="{task}",
        name="{name}",
        saliency=lambda wildcards, input: f"--saliency {input.saliency}" if "saliency" in input.keys() else "",
        options=dataset_options(),
        code=DATASET_CODE,
    log:
        log_path("{task}", "dataset_{name}.log"),
    conda:
        "../envs/pipeline.yaml"
    cache: True
    threads: 1
    resources:
        mem_mb=4000,
        runtime=20,
    shell:
        "python -m tsdpipe.datasets build --task {params.task} --name {params.name}"
        " --demos {input.demos} {params.saliency} {params.options}"
        " --out {output.data} --row {output.row} 2> {log}"


rule frames_table:
    """results/tables/frames.csv (task, dataset, demos, segments, frames, ...) and its Markdown twin."""
    input:
        expand(result("{task}", "datasets", "{name}.json"), task=TASKS, name=DATASET_NAMES),
    output:
        csv=report(result("tables", "frames.csv"), caption="../report/frames.rst", category="Tables"),
        md=result("tables", "frames.md"),
    log:
        log_path("frames_table.log"),
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m tsdpipe.datasets table {input} --csv {output.csv} --md {output.md} 2> {log}"
