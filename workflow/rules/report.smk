# Observability table, confusion matrices and figures (all in the report).


rule observability:
    input:
        predictions="results/predictions.parquet",
        singles="results/predictions_singles.parquet",
        # excluded curves (exclude_reason) and the simulation flags behind them
        features="results/features.parquet",
        linearity=linearity_files(),
        paper=config["paper_table"],
        # the gate's rows (the round-off flip check, learn.roundoff) and per-model figures
        # with `converged` (empty lists: gate disabled)
        convergence_rows=convergence_outputs()[:1],
        convergence_summary=convergence_outputs()[1:2],
        # the trained classifiers, for the missing-level check (learn.leakage)
        model="results/model",
    output:
        csv=report(
            "results/observability.csv",
            caption="../report/observability.rst",
            category="Observability",
            labels={"table": "observability (reference condition)"},
        ),
        md="results/observability.md",
        # duplicate noise-free curves and labels indistinguishable by construction
        duplicates="results/duplicates.csv",
        equivalence="results/equivalence.csv",
        # can the force design alone tell the labels apart? (learn.leakage)
        leakage="results/leakage.csv",
        # can the classifiers read which levels a curve lost? (learn.leakage)
        missing_levels="results/missing_levels.csv",
        # recall on the test set, in grouped CV and leave-one-strength-out (learn.validation)
        validation="results/validation.csv",
        # every row of the paper's Table 2 at the force window it speaks of
        paper_rows="results/paper_rows.csv",
        noise=report(
            jobs.trend_path("noise"),
            caption="../report/trend_table.rst",
            category="Observability",
            labels={"table": "observability vs noise"},
        ),
        levels=report(
            jobs.trend_path("levels"),
            caption="../report/trend_table.rst",
            category="Observability",
            labels={"table": "observability vs number of levels"},
        ),
    log:
        "results/logs/observability.log",
    conda:
        "../envs/obsstudy.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        verdict=config["verdict"],
        seed=config["seed"],
    script:
        "../scripts/observability.py"


rule confusion:
    input:
        predictions="results/predictions.parquet",
    output:
        csv=confusion_files("csv"),
        png=report(
            confusion_files("png"),
            caption="../report/confusion.rst",
            category="Confusion matrices",
        ),
    log:
        "results/logs/confusion.log",
    conda:
        "../envs/obsstudy.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=20,
    params:
        verdict=config["verdict"],
        methods=METHODS,
        noise=NOISE,
    script:
        "../scripts/confusion.py"


rule linearity_figure:
    input:
        linearity=model_linearity_files,
    output:
        report(
            "results/figures/linearity/{model}.png",
            caption="../report/linearity.rst",
            category="Linearity plots",
            labels={"model": "{model}"},
        ),
    log:
        "results/logs/figures/linearity/{model}.log",
    conda:
        "../envs/obsstudy.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    params:
        methods=METHODS,
    script:
        "../scripts/linearity_figure.py"


rule trend_figure:
    input:
        table=jobs.trend_path("{x}"),
    output:
        report(
            "results/figures/observability_vs_{x}.png",
            caption="../report/trend.rst",
            category="Observability",
            labels={"figure": "observability vs {x}"},
        ),
    log:
        "results/logs/figures/observability_vs_{x}.log",
    conda:
        "../envs/obsstudy.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    params:
        column=trend_column,
    script:
        "../scripts/trend_figure.py"
