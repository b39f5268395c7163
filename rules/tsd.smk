# Stage 2: the Trajectory Saliency Detector per task: masks + curves, and the saliency figures.

TSD_CODE = code_digest("tsd")


rule tsd_detect:
    """Precise and agile masks of every demo, with the curves behind them."""
    input:
        demos=rules.demos.output.demos,
    output:
        saliency=result("{task}", "saliency.h5"),
        digest=result("{task}", "saliency.h5.sha256"),
        summary=result("{task}", "saliency.json"),
    log:
        log_path("{task}", "tsd_detect.log"),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    params:
        task="{task}",
        options=tsd_options(),
        code=TSD_CODE,
    shell:
        "python -m tsd detect {input.demos} --out {output.saliency} --summary {output.summary}"
        " {params.options} 2> {log}"


rule tsd_figures:
    """3-D trajectories by label, entropy valleys, centripetal-acceleration peaks."""
    input:
        saliency=rules.tsd_detect.output.saliency,
        demos=rules.demos.output.demos,
    output:
        figures=report(
            multiext(
                figure("{task}", TSD_FIGURE_PREFIX),
                *[f"{n}.{e}" for n in TSD_FIGURES for e in ("png", "pdf")],
            ),
            caption="../report/saliency.rst",
            category="Saliency",
            subcategory="{task}",
        ),
    log:
        log_path("{task}", "tsd_figures.log"),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    params:
        prefix=TSD_FIGURE_PREFIX,  # a file name part, not a folder
        task="{task}",
        code=TSD_CODE,
    shell:
        "python -m tsd plot {input.saliency} --demos {input.demos} --prefix $(dirname {output.figures[0]})/{params.prefix}"
        " --title {params.task} 2> {log}"


rule tsd_convergence:
    """ΔM (agile consensus) and ΔH (entropy curve) as demos are added one at a time."""
    input:
        demos=rules.demos.output.demos,
    output:
        curves=result("{task}", "convergence.json"),
        png=report(
            figure("{task}", "tsd_convergence.png"),
            caption="../report/convergence.rst",
            category="Saliency",
            subcategory="{task}",
        ),
        pdf=figure("{task}", "tsd_convergence.pdf"),
    log:
        log_path("{task}", "tsd_convergence.log"),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    params:
        task="{task}",
        options=tsd_options(),
        code=TSD_CODE,
    shell:
        "python -m tsd convergence {input.demos} --out {output.curves} --figure $(dirname {output.png})/$(basename {output.png} .png)"
        " --title {params.task} {params.options} 2> {log}"
