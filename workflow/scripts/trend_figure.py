"""Rule trend_figure: observability against noise or the number of levels."""

from obsstudy.study import jobs

jobs.run_trend_figure(
    snakemake.input.table,
    snakemake.params.column,
    snakemake.output[0],
    log_path=snakemake.log[0],
)
