"""Rule observability: the measured observability table next to the paper's Table 2."""

from obsstudy.study import jobs

jobs.run_observability(
    snakemake.params.verdict,
    snakemake.input.predictions,
    snakemake.input.paper,
    snakemake.output.csv,
    snakemake.output.md,
    {x: snakemake.output[x] for x in jobs.TREND_BY},
    features_path=snakemake.input.features,
    linearity_paths=list(snakemake.input.linearity),
    convergence_path=(list(snakemake.input.convergence_summary) or [None])[0],
    convergence_rows_path=(list(snakemake.input.convergence_rows) or [None])[0],
    duplicates_csv=snakemake.output.duplicates,
    equivalence_csv=snakemake.output.equivalence,
    leakage_csv=snakemake.output.leakage,
    missing_csv=snakemake.output.missing_levels,
    model_dir=snakemake.input.model,
    validation_csv=snakemake.output.validation,
    paper_rows_csv=snakemake.output.paper_rows,
    singles_path=snakemake.input.singles,
    seed=snakemake.params.seed,
    log_path=snakemake.log[0],
)
