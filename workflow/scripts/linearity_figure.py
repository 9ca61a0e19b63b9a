"""Rule linearity_figure: the paper-style linearity plot of one model."""

from obsstudy.study import jobs

jobs.run_linearity_figure(
    snakemake.wildcards.model,
    list(snakemake.input.linearity),
    snakemake.output[0],
    log_path=snakemake.log[0],
)
