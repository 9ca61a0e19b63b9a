# Classifier: grouped cross-validation, out-of-fold predictions, saved model.


rule classify:
    input:
        features="results/features.parquet",
    output:
        predictions="results/predictions.parquet",
        model=directory("results/model"),
        # the paper's comparison set: the 16 single laws only (classifier not saved)
        singles="results/predictions_singles.parquet",
    log:
        "results/logs/classify.log",
    conda:
        "../envs/obsstudy.yaml"
    threads: 2
    resources:
        mem_mb=2000,
        runtime=60,
    params:
        classifier=config["classifier"],
        seed=config["seed"],
    script:
        "../scripts/classify.py"
