"""Rule warmup: compile the harmonic-balance and engine kernels once."""

from obsstudy.study import jobs

jobs.run_warmup(snakemake.output[0], log_path=snakemake.log[0])
