# Stage 3: the paper's datasets per task (A/B x 1/2/3, ablations, expansion) and the frame-count table.

DATASET_CODE = code_digest("tsdpipe.datasets")
IMAGES_CODE = code_digest("tsdpipe.datasets.images")


rule demo_images:
    """The demos with every camera's image at each recorded state, for tasks whose policies see images."""
    input:
        demos=rules.demos.output.demos,
    output:
        demos=result("{task}", "demos_images.hdf5"),
        digest=result("{task}", "demos_images.hdf5.sha256"),
        report=result("{task}", "demos_images.json"),
    log:
        log_path("{task}", "demo_images.log"),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    resources:
        mem_mb=8000,
        runtime=60,
    params:
        cameras=lambda wildcards: " ".join(task_cameras(wildcards.task)),
        size=lookup(dpath="images/size", within=config),
        code=IMAGES_CODE,
    shell:
        "python -m tsdpipe.datasets.images --demos {input.demos} --out {output.demos}"
        " --cameras {params.cameras} --size {params.size} --report {output.report} --no-progress 2> {log}"


rule full_dataset:
    """A dataset of whole demos (A3, B3) as a standalone Robomimic file, with its frame-count row.

    Built without the TSD masks, so that a TSD setting leaves it (and its policies) cached.
    """
    input:
        demos=lambda wildcards: task_demos(wildcards.task),
    output:
        data=result("{task}", "datasets", "{name}.hdf5"),
        digest=result("{task}", "datasets", "{name}.hdf5.sha256"),
        row=result("{task}", "datasets", "{name}.json"),
    log:
        log_path("{task}", "dataset_{name}.log"),
    wildcard_constraints:
        name="|".join(FULL_DATASETS),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=20,
    params:
        task="{task}",
        name="{name}",
        options=lambda wildcards: dataset_options(wildcards.task),
        code=DATASET_CODE,
    shell:
        "python -m tsdpipe.datasets build --task {params.task} --name {params.name}"
        " --demos {input.demos} {params.options}"
        " --out {output.data} --row {output.row} 2> {log}"


rule dataset:
    """A condensed, random or ablation dataset of a task from its demos and TSD masks.

    Paths enter the command, not the params: the cache key holds no results folder.
    """
    input:
        demos=lambda wildcards: task_demos(wildcards.task),
        saliency=rules.tsd_detect.output.saliency,
    output:
        data=result("{task}", "datasets", "{name}.hdf5"),
        digest=result("{task}", "datasets", "{name}.hdf5.sha256"),
        row=result("{task}", "datasets", "{name}.json"),
    log:
        log_path("{task}", "dataset_{name}.log"),
    wildcard_constraints:
        name="|".join(MASKED_DATASETS),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=20,
    params:
        task="{task}",
        name="{name}",
        options=lambda wildcards: dataset_options(wildcards.task),
        code=DATASET_CODE,
    shell:
        "python -m tsdpipe.datasets build --task {params.task} --name {params.name}"
        " --demos {input.demos} --saliency {input.saliency} {params.options}"
        " --out {output.data} --row {output.row} 2> {log}"


EXPANSION_CODE = code_digest("tsdpipe.datasets.expansion")


rule expansion_datasets:
    """A3_expand_salient (A3 + simulator re-recordings of held-out salient intervals) and
    A3_expand_full (A3 + as many frames of whole held-out demos), with rows and a cost report.
    """
    input:
        demos=rules.demos.output.demos,
        saliency=rules.tsd_detect.output.saliency,
    output:
        salient=result("{task}", "datasets", "A3_expand_salient.hdf5"),
        salient_digest=result("{task}", "datasets", "A3_expand_salient.hdf5.sha256"),
        salient_row=result("{task}", "datasets", "A3_expand_salient.json"),
        full=result("{task}", "datasets", "A3_expand_full.hdf5"),
        full_digest=result("{task}", "datasets", "A3_expand_full.hdf5.sha256"),
        full_row=result("{task}", "datasets", "A3_expand_full.json"),
        report=result("{task}", "datasets", "expansion.json"),
    log:
        log_path("{task}", "dataset_expansion.log"),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    resources:
        mem_mb=3000,
        runtime=60,
    params:
        task="{task}",  # the cache key hashes params, not wildcards
        options=lambda wildcards: dataset_options(wildcards.task),
        expansion=expansion_options(),
        code=EXPANSION_CODE,
    shell:
        "python -m tsdpipe.datasets.expansion build --task {params.task} --demos {input.demos}"
        " --saliency {input.saliency} {params.options} {params.expansion}"
        " --out-salient {output.salient} --row-salient {output.salient_row}"
        " --out-full {output.full} --row-full {output.full_row} --report {output.report}"
        " --no-progress 2> {log}"


rule frames_table:
    """results/tables/frames.csv (task, dataset, demos, segments, frames, ...) and its Markdown twin."""
    input:
        rows=expand(rules.dataset.output.row, task=TASKS, name=DATASET_NAMES),
    output:
        csv=report(
            result("tables", "frames.csv"),
            caption="../report/frames.rst",
            category="Tables",
        ),
        md=result("tables", "frames.md"),
    log:
        log_path("frames_table.log"),
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m tsdpipe.datasets table {input.rows} --csv {output.csv} --md {output.md} 2> {log}"
