"""Rule classify_technique: the classifier of one technique and its predictions."""

from obsstudy.study import jobs

jobs.run_classify_technique(
    snakemake.params.classifier,
    snakemake.params.seed,
    snakemake.wildcards.technique,
    snakemake.input.features,
    snakemake.output.predictions,
    snakemake.output.model,
    log_path=snakemake.log[0],
)
