# Stage 6: the tables, figures, summary and provenance manifest a user looks at.


rule summary:
    """results/summary.md: per task, frames and success of every dataset side by side."""
    input:
        frames=rules.frames_table.output.csv,
        success=rules.success_table.output.csv,
        comparisons=rules.comparisons.output.csv,
        failures=rules.failures.output.csv,
        failure_comparisons=rules.failures.output.comparisons,
    output:
        md=report(
            result("summary.md"), caption="../report/summary.rst", category="Tables"
        ),
    log:
        log_path("summary.log"),
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m tsdpipe.reports summary --frames {input.frames} --success {input.success}"
        " --comparisons {input.comparisons} --failures {input.failures}"
        " --failure-comparisons {input.failure_comparisons} --out {output.md} 2> {log}"


rule result_figures:
    """Success vs frames per task, the ablation and expansion bars, the comparisons' forest plot,
    the failure classes per task."""
    input:
        frames=rules.frames_table.output.csv,
        success=rules.success_table.output.csv,
        comparisons=rules.comparisons.output.csv,
        failures=rules.failures.output.csv,
    output:
        success_vs_frames=report(
            multiext(figure("success_vs_frames"), ".png", ".pdf"),
            caption="../report/success_vs_frames.rst",
            category="Results",
        ),
        ablations=report(
            multiext(figure("ablations"), ".png", ".pdf"),
            caption="../report/ablations.rst",
            category="Results",
        ),
        expansion=report(
            multiext(figure("expansion"), ".png", ".pdf"),
            caption="../report/expansion.rst",
            category="Results",
        ),
        comparisons=report(
            multiext(figure("comparisons"), ".png", ".pdf"),
            caption="../report/forest.rst",
            category="Results",
        ),
        failures=report(
            multiext(figure("failures"), ".png", ".pdf"),
            caption="../report/failures_figure.rst",
            category="Results",
        ),
    log:
        log_path("result_figures.log"),
    conda:
        "../envs/pipeline.yaml"
    params:
        stem=lambda wildcards, output: {
            name: output[name][0].removesuffix(".png") for name in RESULT_FIGURES
        },
    shell:
        "python -m tsdpipe.reports figures --frames {input.frames} --success {input.success}"
        " --comparisons {input.comparisons} --success-vs-frames {params.stem[success_vs_frames]}"
        " --ablations {params.stem[ablations]} --expansion {params.stem[expansion]}"
        " --forest {params.stem[comparisons]} --failures {input.failures}"
        " --failure-bars {params.stem[failures]} 2> {log}"


rule manifest:
    """results/manifest.json: sha256 of every artifact, the configuration, the code version."""
    input:
        artifacts=manifest_inputs(),
    output:
        manifest=result("manifest.json"),
    log:
        log_path("manifest.log"),
    conda:
        "../envs/pipeline.yaml"
    params:
        config=shlex.quote(json.dumps(config, sort_keys=True)),
        repo=str(REPO),
    shell:
        "python -m tsdpipe.reports manifest {input.artifacts} --config-json {params.config}"
        " --repo {params.repo} --out {output.manifest} 2> {log}"
