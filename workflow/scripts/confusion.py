"""Rule confusion: row-normalised confusion matrices (CSV and PNG)."""

from obsstudy.study import jobs

jobs.run_confusion(
    snakemake.params.verdict,
    snakemake.params.methods,
    snakemake.params.noise,
    snakemake.input.predictions,
    list(snakemake.output.csv),
    list(snakemake.output.png),
    log_path=snakemake.log[0],
)
