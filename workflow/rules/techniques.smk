# Measurements beyond the linearity plot (obsstudy.learn.techniques): one classifier
# and one observability table per technique, their summary and the classes they split.

TECHNIQUES = list(config["techniques"])


wildcard_constraints:
    technique="|".join(t for t in TECHNIQUES if t != "plot") or "none",


def technique_outputs():
    """The technique comparison's outputs (none with the plot alone)."""
    if TECHNIQUES == ["plot"]:
        return []
    return (
        [jobs.technique_table_path(t) for t in TECHNIQUES]
        + list(jobs.TECHNIQUE_OUTPUTS.values())
        + technique_confusion_files()
    )


def technique_confusion_files():
    return [f for t in TECHNIQUES for f in jobs.technique_confusion_paths(t, METHODS)]


rule classify_technique:
    input:
        features="results/features.parquet",
    output:
        predictions="results/techniques/{technique}/predictions.parquet",
        model=directory("results/techniques/{technique}/model"),
    log:
        "results/logs/classify_{technique}.log",
    conda:
        "../envs/obsstudy.yaml"
    # one thread each: the technique classifiers run beside each other and the plot's
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    params:
        classifier={**config["classifier"], "threads": 1},
        seed=config["seed"],
    script:
        "../scripts/classify_technique.py"


rule techniques:
    input:
        predictions=[jobs.technique_predictions(t) for t in TECHNIQUES],
        features="results/features.parquet",
        equivalence="results/equivalence.csv",
    output:
        **jobs.TECHNIQUE_OUTPUTS,
        confusion=technique_confusion_files(),
        tables=[jobs.technique_table_path(t) for t in TECHNIQUES],
    log:
        "results/logs/techniques.log",
    conda:
        "../envs/obsstudy.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        verdict=config["verdict"],
        techniques=TECHNIQUES,
    script:
        "../scripts/techniques.py"
