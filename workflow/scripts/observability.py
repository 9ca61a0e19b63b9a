"""Rule observability: the measured observability table next to the paper's Table 2."""

from obsstudy.study import jobs

jobs.run_observability(
    snakemake.params.verdict,
    snakemake.input.predictions,
    snakemake.input.paper,
    snakemake.output.csv,
    snakemake.output.md,
    {"noise": snakemake.output.noise, "levels": snakemake.output.levels},
    features_path=snakemake.input.features,
    linearity_paths=list(snakemake.input.linearity),
    duplicates_csv=snakemake.output.duplicates,
    equivalence_csv=snakemake.output.equivalence,
    log_path=snakemake.log[0],
)
