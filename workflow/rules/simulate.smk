# Grid and simulations: one job per model x method x chunk of its grid.


# the grid's only input is the configuration (params: a change reruns the model)
rule grid:
    output:
        "results/grid/{model}.json",
    log:
        "results/logs/grid/{model}.log",
    params:
        study=model_study_config,
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    conda:
        "../envs/obsstudy.yaml"
    script:
        "../scripts/grid.py"


# compiles the numerical kernels once, before the simulation jobs start in parallel
rule warmup:
    output:
        "results/warmup.json",
    log:
        "results/logs/warmup.log",
    params:
        models=study.WARMUP_MODELS,
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "../envs/obsstudy.yaml"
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
    params:
        chunk=lambda wildcards: int(wildcards.chunk),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=sim_runtime,
    conda:
        "../envs/obsstudy.yaml"
    script:
        "../scripts/simulate.py"
