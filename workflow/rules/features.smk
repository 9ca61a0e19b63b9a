# Features of the normalised linearity plots, with measurement noise.


rule features:
    input:
        linearity=linearity_files(),
    output:
        "results/features.parquet",
    log:
        "results/logs/features.log",
    params:
        features=config["features"],
        seed=config["seed"],
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    conda:
        "../envs/obsstudy.yaml"
    script:
        "../scripts/features.py"
