# Stage 6: the tables, figures, summary and provenance manifest a user looks at.


rule summary:
    """results/summary.md: per task, frames and success of every dataset side by side."""
    input:
        frames=result("tables", "frames.csv"),
        success=result("tables", "success.csv"),
        comparisons=result("tables", "comparisons.csv"),
    output:
        report(result("summary.md"), caption="../report/summary.rst", category="Tables"),
    log:
        log_path("summary.log"),
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m tsdpipe.reports summary --frames {input.frames} --success {input.success}"
        " --comparisons {input.comparisons} --out {output} 2> {log}"


rule result_figures:
    """Success vs frames per task, the ablation and expansion bars, the comparisons' forest plot."""
    input:
        frames=result("tables", "frames.csv"),
        success=result("tables", "success.csv"),
        comparisons=result("tables", "comparisons.csv"),
    output:
        success_vs_frames=report(
            multiext(figure("success_vs_frames"), ".png", ".pdf"),
            caption="../report/success_vs_frames.rst",
            category="Results",
        ),
        ablations=report(
            multiext(figure("ablations"), ".png", ".pdf"), caption="../report/ablations.rst", category="Results"
        ),
        expansion=report(
            multiext(figure("expansion"), ".png", ".pdf"), caption="../report/expansion.rst", category="Results"
        ),
        comparisons=report(
            multiext(figure("comparisons"), ".png", ".pdf"), caption="../report/forest.rst", category="Results"
        ),
    params:
        stem=lambda wildcards, output: {name: output[name][0].removesuffix(".png") for name in RESULT_FIGURES},
    log:
        log_path("result_figures.log"),
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m tsdpipe.reports figures --frames {input.frames} --success {input.success}"
        " --comparisons {input.comparisons} --success-vs-frames {params.stem[success_vs_frames]}"
        " --ablations {params.stem[ablations]} --expansion {params.stem[expansion]}"
        " --forest {params.stem[comparisons]} 2> {log}"


rule manifest:
    """results/manifest.json: sha256 of every artifact, the configuration, the code version."""
    input:
        artifacts=manifest_inputs(),
    output:
        result("manifest.json"),
    params:
        config=shlex.quote(json.dumps(config, sort_keys=True)),
        repo=str(REPO),
    log:
        log_path("manifest.log"),
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m tsdpipe.reports manifest {input.artifacts} --config-json {params.config}"
        " --repo {params.repo} --out {output} 2> {log}"
