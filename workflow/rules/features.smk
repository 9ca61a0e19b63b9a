# Features of the normalised linearity plots, with measurement noise.


rule features:
    input:
        linearity=linearity_files(),
    output:
        "results/features.parquet",
    log:
        "results/logs/features.log",
    conda:
        "../envs/obsstudy.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    params:
        features=config["features"],
        seed=config["seed"],
    script:
        "../scripts/features.py"
