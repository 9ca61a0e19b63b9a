"""Rule warmup: compile the harmonic-balance and engine kernels once."""

from obsstudy import study

study.run_warmup(snakemake.output[0], log_path=snakemake.log[0])
