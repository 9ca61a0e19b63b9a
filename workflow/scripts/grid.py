"""Rule grid: resolved grid, force designs and reference forces of one model."""

from obsstudy import study

study.run_grid(
    snakemake.params.study,
    snakemake.wildcards.model,
    snakemake.output[0],
    log_path=snakemake.log[0],
)
