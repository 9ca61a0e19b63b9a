"""Rule grid: resolved grid, force designs and reference forces of one model."""

from obsstudy.study import jobs

jobs.run_grid(
    snakemake.params.study,
    snakemake.wildcards.model,
    snakemake.output[0],
    log_path=snakemake.log[0],
)
