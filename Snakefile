# obsstudy: which structural nonlinearities can be told apart from linearity plots?
# Study definition: config.yaml (schema and defaults: src/obsstudy/study/config.schema.yaml).
# Rules: workflow/rules/*.smk; what each rule does and writes: docs/workflow.md.
#
#   snakemake -j2                                    # the default study
#   snakemake -j2 --configfile config/quick.yaml     # the quick study (docs/workflow.md, Performance)
#   snakemake --report results/report.html           # the report of a finished run

from snakemake.utils import min_version

min_version("9.0")


configfile: "config.yaml"


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/simulate.smk"
include: "workflow/rules/features.smk"
include: "workflow/rules/classify.smk"
include: "workflow/rules/convergence.smk"
include: "workflow/rules/techniques.smk"
include: "workflow/rules/report.smk"


localrules:
    all,
    observability,
    confusion,
    trend_figure,
    techniques,


rule all:
    default_target: True
    input:
        all_outputs(),
