# Convergence gate of the swept sines: one job per model reruns a sample of its
# study sweeps with a 4x finer step and a 3x slower rate (obsstudy.study.convergence).


localrules:
    convergence_summary,


def convergence_enabled():
    return bool(config["convergence"]["enabled"]) and "time" in METHODS


def convergence_outputs():
    """The gate's study-wide outputs (none if it is disabled or there is no time method)."""
    if not convergence_enabled():
        return []
    return [
        "results/convergence.csv",
        "results/convergence_summary.csv",
        "results/convergence.md",
    ]


def model_time_linearity_files(wildcards):
    return [f for f in linearity_files(wildcards.model) if "/time-chunk" in f]


rule convergence:
    input:
        grid="results/grid/{model}.json",
        linearity=model_time_linearity_files,
    output:
        "results/convergence/{model}.csv",
    log:
        "results/logs/convergence/{model}.log",
    conda:
        "../envs/obsstudy.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    params:
        convergence=config["convergence"],
    script:
        "../scripts/convergence.py"


rule convergence_summary:
    input:
        expand("results/convergence/{model}.csv", model=MODELS),
    output:
        rows="results/convergence.csv",
        summary="results/convergence_summary.csv",
        md="results/convergence.md",
    log:
        "results/logs/convergence_summary.log",
    conda:
        "../envs/obsstudy.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    params:
        convergence=config["convergence"],
    script:
        "../scripts/convergence.py"
