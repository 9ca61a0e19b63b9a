# Shared definitions: configuration check, the study's model list, file names
# and input functions. Functions only (no rules); the study logic lives in the
# obsstudy package.

from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

from obsstudy.study import config as study_config
from obsstudy.study import grid
from obsstudy.study import jobs
from obsstudy.errors import InputError

# types, ranges and defaults (filled into config) from the package's schema
validate(config, study_config.SCHEMA_PATH)
# model ids, parameter names and values, force designs: fail before any job runs
try:
    grid.validate_study(config)
except InputError as e:
    raise WorkflowError(f"invalid study configuration: {e}") from None

MODELS = grid.model_ids(config)
METHODS = grid.methods(config)
NOISE = list(config["features"]["noise"])
# the syntax of a model id (anchored), as the schema writes it
MODEL_ID = study_config.schema()["$defs"]["model_id"]["pattern"]


wildcard_constraints:
    model=MODEL_ID.removeprefix("^").removesuffix("$"),
    method="|".join(grid.METHODS),
    chunk=f"[0-9]{{{grid.CHUNK_DIGITS}}}",
    x="|".join(jobs.TREND_BY),


def linearity_files(model=None):
    """Partition files of the simulation jobs (of one model, or all)."""
    return [
        grid.linearity_path(m, meth, c)
        for m, meth, c in grid.jobs(config)
        if model is None or m == model
    ]


def model_linearity_files(wildcards):
    return linearity_files(wildcards.model)


def model_study_config(wildcards):
    """The part of the configuration that determines one model's simulations."""
    return grid.model_config(config, wildcards.model)


def confusion_files(ext):
    return jobs.confusion_files("results/confusion", METHODS, NOISE, ext)


def trend_column(wildcards):
    """Column of the trend table ``x`` (``jobs.TREND_BY``)."""
    return jobs.TREND_BY[wildcards.x]


def sim_runtime(wildcards):
    """Runtime estimate [min] of one simulation job (for cluster schedulers)."""
    return 60 if wildcards.method == "time" else 10


def all_outputs():
    return (
        [
            "results/features.parquet",
            "results/predictions.parquet",
            "results/model",
            "results/observability.csv",
            "results/observability.md",
        ]
        + [jobs.trend_path(x) for x in jobs.TREND_BY]
        + [f"results/figures/observability_vs_{x}.png" for x in jobs.TREND_BY]
        + confusion_files("csv")
        + confusion_files("png")
        + expand("results/figures/linearity/{model}.png", model=MODELS)
        # convergence gate (workflow/rules/convergence.smk)
        + convergence_outputs()
        # measurements beyond the plot (workflow/rules/techniques.smk)
        + technique_outputs()
    )
