"""Rule features: feature rows of every curve, noise level and number of levels."""

from obsstudy.study import jobs

jobs.run_features(
    snakemake.params.features,
    snakemake.params.seed,
    list(snakemake.input.linearity),
    snakemake.output[0],
    log_path=snakemake.log[0],
)
