"""Rule classify: grouped cross-validated predictions and the trained classifier."""

from obsstudy.study import jobs

jobs.run_classify(
    snakemake.params.classifier,
    snakemake.params.seed,
    snakemake.input.features,
    snakemake.output.predictions,
    snakemake.output.model,
    singles_path=snakemake.output.singles,
    log_path=snakemake.log[0],
)
