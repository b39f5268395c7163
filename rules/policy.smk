# Stages 4-5: a Diffusion Policy per (task, dataset, seed), evaluated by robosuite rollouts.

POLICY_CODE = code_digest("policy")


rule train_policy:
    """EMA checkpoint and training figures (steps, samples/s, loss curve) in train.json.

    Resumes from the job's own checkpoint after an interruption (same config and data only).
    """
    input:
        result("{task}", "datasets", "{name}.hdf5"),
    output:
        policy=result("{task}", "policies", "{name}", "seed{seed}", "policy.pt"),
        digest=result("{task}", "policies", "{name}", "seed{seed}", "policy.pt.sha256"),
        summary=result("{task}", "policies", "{name}", "seed{seed}", "train.json"),
    params:
        key="{task}/{name}/{seed}",  # the cache key hashes params, not wildcards
        seed="{seed}",
        options=lambda wildcards: policy_options(wildcards.task),
        out_dir=lambda wildcards, output: os.path.dirname(output.policy),
        code=POLICY_CODE,
    log:
        log_path("{task}", "train_{name}_seed{seed}.log"),
    conda:
        "../envs/pipeline.yaml"
    cache: True
    threads: 1
    resources:
        mem_mb=3000,
        runtime=120,
    shell:
        "python -m policy train --data {input} --out {params.out_dir} --auto-resume --no-progress"
        " --set seed={params.seed} --set num_threads={threads} {params.options} 2> {log}"


rule evaluate_policy:
    """Per-episode outcomes of robosuite rollouts from seeded initial states unseen in training.

    Every policy of a task starts episode i from the same state (policy.eval_seed): paired.
    """
    input:
        policy=result("{task}", "policies", "{name}", "seed{seed}", "policy.pt"),
        data=result("{task}", "datasets", "{name}.hdf5"),
    output:
        result("{task}", "eval", "{name}", "seed{seed}.json"),
    params:
        key="{task}/{name}/{seed}",
        eval_seed=POLICY["eval_seed"],
        name="{name}",
        episodes=lambda wildcards: eval_episodes(wildcards.task),
        workers=POLICY["eval_workers"],
        code=POLICY_CODE,
    log:
        log_path("{task}", "eval_{name}_seed{seed}.log"),
    conda:
        "../envs/pipeline.yaml"
    cache: True
    threads: POLICY["eval_workers"]
    resources:
        mem_mb=2000 * POLICY["eval_workers"],
        runtime=60,
    shell:
        "python -m policy evaluate --policy {input.policy} --data {input.data} --episodes {params.episodes}"
        " --seed {params.eval_seed} --workers {params.workers} --tag dataset={params.name}"
        " --out {output} 2> {log}"


rule success_table:
    """results/tables/success.csv: task, dataset, seed, eval_seed, episodes, successes, success_rate."""
    input:
        eval_targets(),
    output:
        report(result("tables", "success.csv"), caption="../report/success.rst", category="Tables"),
    log:
        log_path("success_table.log"),
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m tsdpipe.reports success {input} --csv {output} 2> {log}"


rule comparisons:
    """results/tables/comparisons.csv: paired differences of pooled success between datasets."""
    input:
        eval_targets(),
    output:
        report(result("tables", "comparisons.csv"), caption="../report/comparisons.rst", category="Tables"),
    log:
        log_path("comparisons.log"),
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m tsdpipe.reports comparisons {input} --csv {output} 2> {log}"
