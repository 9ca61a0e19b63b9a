# Grid and simulations: one job per model x method x chunk of its grid.


# the grid's only input is the configuration (params: a change reruns the model)
rule grid:
    output:
        "results/grid/{model}.json",
    log:
        "results/logs/grid/{model}.log",
    conda:
        "../envs/obsstudy.yaml"
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    params:
        study=model_study_config,
    script:
        "../scripts/grid.py"


# compiles the numerical kernels once, before the simulation jobs start in parallel
rule warmup:
    output:
        "results/warmup.json",
    log:
        "results/logs/warmup.log",
    conda:
        "../envs/obsstudy.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        models=jobs.WARMUP_MODELS,
    script:
        "../scripts/warmup.py"


rule simulate:
    input:
        grid="results/grid/{model}.json",
        # order only: a newer warm-up file does not rerun the simulations
        warmup=ancient("results/warmup.json"),
    output:
        "results/linearity/model={model}/{method}-chunk{chunk}.parquet",
    log:
        "results/logs/simulate/{model}/{method}-chunk{chunk}.log",
    conda:
        "../envs/obsstudy.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=sim_runtime,
    params:
        chunk=lambda wildcards: int(wildcards.chunk),
    script:
        "../scripts/simulate.py"
