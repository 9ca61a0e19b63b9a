"""Rule simulate: linearity rows of one model x method x chunk of its grid."""

from obsstudy.study import jobs

jobs.run_simulation_job(
    snakemake.input.grid,
    snakemake.wildcards.method,
    snakemake.params.chunk,
    snakemake.output[0],
    log_path=snakemake.log[0],
    threads=snakemake.threads,
    fail_job=snakemake.config.get("debug", {}).get("fail_job"),
)
