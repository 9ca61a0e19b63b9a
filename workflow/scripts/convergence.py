"""Rules convergence (one model's sample rerun) and convergence_summary (all models)."""

from obsstudy.study import jobs

if snakemake.rule == "convergence":
    jobs.run_convergence(
        snakemake.params.convergence,
        snakemake.input.grid,
        list(snakemake.input.linearity),
        snakemake.output[0],
        log_path=snakemake.log[0],
        threads=snakemake.threads,
    )
else:
    jobs.run_convergence_summary(
        snakemake.params.convergence,
        list(snakemake.input),
        snakemake.output.rows,
        snakemake.output.summary,
        snakemake.output.md,
        log_path=snakemake.log[0],
    )
