# Classifier: grouped cross-validation, out-of-fold predictions, saved model.


rule classify:
    input:
        features="results/features.parquet",
    output:
        predictions="results/predictions.parquet",
        model=directory("results/model"),
    log:
        "results/logs/classify.log",
    params:
        classifier=config["classifier"],
        seed=config["seed"],
    threads: 2
    resources:
        mem_mb=2000,
        runtime=60,
    conda:
        "../envs/obsstudy.yaml"
    script:
        "../scripts/classify.py"
