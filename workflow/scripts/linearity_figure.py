"""Rule linearity_figure: the paper-style linearity plot of one model, beside it the force-state
map and the harmonic distortion of one swept-sine curve (``plots.linearity_figure``)."""

from obsstudy.study import jobs

jobs.run_linearity_figure(
    snakemake.wildcards.model,
    list(snakemake.input.linearity),
    snakemake.output[0],
    log_path=snakemake.log[0],
)
