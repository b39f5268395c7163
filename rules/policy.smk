# Stages 4-5: a Diffusion Policy per (task, dataset, seed), evaluated by robosuite rollouts.

# Separate keys: an edit to the evaluation code leaves trained policies cached.
TRAIN_CODE = code_digest("policy.train_cli")
EVALUATE_CODE = code_digest("policy.evaluate_cli")


rule train_policy:
    """EMA checkpoint and training figures (steps, samples/s, loss curve) in train.json.

    Resumes from the job's own checkpoint after an interruption (same config and data only).
    """
    input:
        data=rules.dataset.output.data,
    output:
        policy=result("{task}", "policies", "{name}", "seed{seed}", "policy.pt"),
        digest=result("{task}", "policies", "{name}", "seed{seed}", "policy.pt.sha256"),
        summary=result("{task}", "policies", "{name}", "seed{seed}", "train.json"),
    log:
        log_path("{task}", "train_{name}_seed{seed}.log"),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: 1
    resources:
        mem_mb=3000,
        runtime=120,
    params:
        key="{task}/{name}/{seed}",  # the cache key hashes params, not wildcards
        seed="{seed}",
        options=lambda wildcards: policy_options(wildcards.task),
        code=TRAIN_CODE,
    shell:
        "python -m policy.train_cli --data {input.data} --out $(dirname {output.policy}) --auto-resume --no-progress"
        " --set seed={params.seed} --set num_threads={threads} {params.options} 2> {log}"


rule evaluate_policy:
    """Per-episode outcomes of robosuite rollouts from seeded initial states unseen in training.

    Every policy of a task starts episode i from the same state (policy.eval_seed): paired.
    """
    input:
        policy=rules.train_policy.output.policy,
        data=rules.dataset.output.data,
    output:
        outcomes=result("{task}", "eval", "{name}", "seed{seed}.json"),
    log:
        log_path("{task}", "eval_{name}_seed{seed}.log"),
    cache: True
    conda:
        "../envs/pipeline.yaml"
    threads: lookup(dpath="policy/eval_workers", within=config)
    resources:
        mem_mb=lambda wildcards: evaluation_memory_mb(wildcards.task),
        runtime=60,
    params:
        key="{task}/{name}/{seed}",
        eval_seed=lookup(dpath="policy/eval_seed", within=config),
        name="{name}",
        episodes=lambda wildcards: task_episodes(wildcards.task),
        workers=lookup(dpath="policy/eval_workers", within=config),
        max_steps=lookup(dpath="policy/eval_max_steps", within=config),
        code=EVALUATE_CODE,
    shell:
        "python -m policy.evaluate_cli --policy {input.policy} --data {input.data} --episodes {params.episodes}"
        " --seed {params.eval_seed} --workers {params.workers} --max-steps {params.max_steps}"
        " --tag dataset={params.name}"
        " --out {output.outcomes} 2> {log}"


rule success_table:
    """results/tables/success.csv: task, dataset, seed, eval_seed, episodes, successes, success_rate."""
    input:
        outcomes=eval_targets(),
    output:
        csv=report(
            result("tables", "success.csv"),
            caption="../report/success.rst",
            category="Tables",
        ),
    log:
        log_path("success_table.log"),
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m tsdpipe.reports success {input.outcomes} --csv {output.csv} 2> {log}"


rule cost_table:
    """results/tables/cost.csv: core-hours of training and evaluation per task and dataset."""
    input:
        trainings=train_summaries(),
        evaluations=eval_targets(),
    output:
        csv=report(
            result("tables", "cost.csv"),
            caption="../report/cost.rst",
            category="Tables",
        ),
    log:
        log_path("cost_table.log"),
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m tsdpipe.reports cost --trainings {input.trainings}"
        " --evaluations {input.evaluations} --csv {output.csv} 2> {log}"


rule comparisons:
    """results/tables/comparisons.csv: paired differences of pooled success between datasets."""
    input:
        outcomes=eval_targets(),
    output:
        csv=report(
            result("tables", "comparisons.csv"),
            caption="../report/comparisons.rst",
            category="Tables",
        ),
    log:
        log_path("comparisons.log"),
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m tsdpipe.reports comparisons {input.outcomes} --csv {output.csv} 2> {log}"


rule failures:
    """results/tables/failures.csv: each policy's episodes by the phase they failed after and how;
    failure_comparisons.csv: paired differences of those shares between datasets, with how precise
    and agile the demos' way to each phase is (replay check's phase steps, TSD's masks).
    """
    input:
        outcomes=eval_targets(),
        replays=expand(rules.replay_check.output.replay, task=TASKS),
        saliency=expand(rules.tsd_detect.output.saliency, task=TASKS),
    output:
        csv=report(
            result("tables", "failures.csv"),
            caption="../report/failures.rst",
            category="Tables",
        ),
        comparisons=report(
            result("tables", "failure_comparisons.csv"),
            caption="../report/failure_comparisons.rst",
            category="Tables",
        ),
    log:
        log_path("failures.log"),
    conda:
        "../envs/pipeline.yaml"
    params:
        skills=lambda wildcards, input: " ".join(
            f"--skills {task} {replay} {saliency}"
            for task, replay, saliency in zip(TASKS, input.replays, input.saliency)
        ),
    shell:
        "python -m tsdpipe.reports failures {input.outcomes} --csv {output.csv}"
        " --comparisons-csv {output.comparisons} {params.skills} 2> {log}"
