# Recorded LeRobot datasets (config `recordings`): TSD, its figures and convergence, and the
# paper's datasets written as LeRobot datasets, with their frame-count table. No policies.

RECORDED_CODE = code_digest("tsdpipe.datasets.recorded")


rule recording_saliency:
    """Precise and agile masks of every episode of a recording."""
    input:
        files=lambda wildcards: recording_files(wildcards.recording, videos=False),
    output:
        saliency=result("recorded", "{recording}", "saliency.h5"),
        digest=result("recorded", "{recording}", "saliency.h5.sha256"),
        summary=result("recorded", "{recording}", "saliency.json"),
    log:
        log_path("recorded", "{recording}", "tsd_detect.log"),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    params:
        path=lambda wildcards: recording_setting(wildcards.recording, "path"),
        reader=lambda wildcards: recording_reader(wildcards.recording),
        options=tsd_options(),
        code=TSD_CODE,
    shell:
        "python -m tsd detect {params.path} {params.reader} --out {output.saliency}"
        " --summary {output.summary} {params.options} 2> {log}"


rule recording_figures:
    """3-D paths by label, entropy valleys, centripetal-acceleration peaks of a recording."""
    input:
        saliency=rules.recording_saliency.output.saliency,
        files=lambda wildcards: recording_files(wildcards.recording, videos=False),
    output:
        figures=report(
            multiext(
                figure("recorded", "{recording}", TSD_FIGURE_PREFIX),
                *[f"{n}.{e}" for n in TSD_FIGURES for e in ("png", "pdf")],
            ),
            caption="../report/saliency_recorded.rst",
            category="Recordings",
            subcategory="{recording}",
        ),
    log:
        log_path("recorded", "{recording}", "tsd_figures.log"),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    params:
        prefix=TSD_FIGURE_PREFIX,  # a file name part, not a folder
        path=lambda wildcards: recording_setting(wildcards.recording, "path"),
        reader=lambda wildcards: recording_reader(
            wildcards.recording, orientation=False
        ),
        code=TSD_CODE,
    shell:
        "python -m tsd plot {input.saliency} --demos {params.path} {params.reader}"
        " --prefix $(dirname {output.figures[0]})/{params.prefix} --title {wildcards.recording} 2> {log}"


rule recording_convergence:
    """ΔM and ΔH of a recording as episodes are added one at a time."""
    input:
        files=lambda wildcards: recording_files(wildcards.recording, videos=False),
    output:
        curves=result("recorded", "{recording}", "convergence.json"),
        png=report(
            figure("recorded", "{recording}", "tsd_convergence.png"),
            caption="../report/convergence.rst",
            category="Recordings",
            subcategory="{recording}",
        ),
        pdf=figure("recorded", "{recording}", "tsd_convergence.pdf"),
    log:
        log_path("recorded", "{recording}", "tsd_convergence.log"),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    params:
        path=lambda wildcards: recording_setting(wildcards.recording, "path"),
        reader=lambda wildcards: recording_reader(wildcards.recording),
        options=tsd_options(),
        code=TSD_CODE,
    shell:
        "python -m tsd convergence {params.path} {params.reader} --out {output.curves}"
        " --figure $(dirname {output.png})/$(basename {output.png} .png) --title {wildcards.recording} {params.options} 2> {log}"


rule recording_full_dataset:
    """A dataset of whole episodes of a recording (A3, B3) as a LeRobot v3.0 dataset, with its row."""
    input:
        files=lambda wildcards: recording_files(wildcards.recording, videos=True),
    output:
        data=directory(result("recorded", "{recording}", "datasets", "{name}")),
        row=result("recorded", "{recording}", "datasets", "{name}.json"),
    log:
        log_path("recorded", "{recording}", "dataset_{name}.log"),
    wildcard_constraints:
        name="|".join(FULL_DATASETS),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    params:
        path=lambda wildcards: recording_setting(wildcards.recording, "path"),
        recording="{recording}",  # the cache key hashes params, not wildcards
        name="{name}",
        options=dataset_options(),
        code=RECORDED_CODE,
    shell:
        "python -m tsdpipe.datasets.recorded build --recording {params.path} --task {params.recording}"
        " --name {params.name} {params.options} --out {output.data}"
        " --row {output.row} 2> {log}"


rule recording_dataset:
    """A condensed, random or ablation dataset of a recording as a LeRobot v3.0 dataset, with its row."""
    input:
        files=lambda wildcards: recording_files(wildcards.recording, videos=True),
        saliency=rules.recording_saliency.output.saliency,
    output:
        data=directory(result("recorded", "{recording}", "datasets", "{name}")),
        row=result("recorded", "{recording}", "datasets", "{name}.json"),
    log:
        log_path("recorded", "{recording}", "dataset_{name}.log"),
    wildcard_constraints:
        name="|".join(MASKED_DATASETS),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    params:
        path=lambda wildcards: recording_setting(wildcards.recording, "path"),
        recording="{recording}",  # the cache key hashes params, not wildcards
        name="{name}",
        options=dataset_options(),
        code=RECORDED_CODE,
    shell:
        "python -m tsdpipe.datasets.recorded build --recording {params.path} --task {params.recording}"
        " --name {params.name} --saliency {input.saliency} {params.options} --out {output.data}"
        " --row {output.row} 2> {log}"


rule recording_frames_table:
    """results/tables/frames_recorded.csv: frames of every dataset of every recording."""
    input:
        rows=expand(
            rules.recording_dataset.output.row,
            recording=RECORDINGS,
            name=RECORDED_DATASET_NAMES,
        ),
    output:
        csv=report(
            result("tables", "frames_recorded.csv"),
            caption="../report/frames.rst",
            category="Recordings",
        ),
        md=result("tables", "frames_recorded.md"),
    log:
        log_path("frames_recorded_table.log"),
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m tsdpipe.datasets table {input.rows} --csv {output.csv} --md {output.md} 2> {log}"


# Only the recordings: `snakemake -j2 recordings`.
rule recordings:
    input:
        recording_targets(),
