"""Rule techniques: one observability table per technique, the summary and the split classes."""

from obsstudy.study import jobs

techniques = list(snakemake.params.techniques)
jobs.run_techniques(
    snakemake.params.verdict,
    dict(zip(techniques, snakemake.input.predictions, strict=True)),
    snakemake.input.features,
    snakemake.input.equivalence,
    dict(zip(techniques, snakemake.output.tables, strict=True)),
    snakemake.output.summary,
    snakemake.output.first,
    snakemake.output.split,
    snakemake.output.md,
    snakemake.output.figure,
    list(snakemake.output.confusion),
    log_path=snakemake.log[0],
)
