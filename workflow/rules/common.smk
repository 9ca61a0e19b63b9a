# Shared definitions: the study's model list, file names and input functions.
# Functions only (no rules); the study logic lives in the obsstudy package.

from snakemake.exceptions import WorkflowError

from obsstudy.study import grid
from obsstudy.study import jobs
from obsstudy.errors import InputError

# model ids, parameter names and values, force designs: fail before any job runs
try:
    grid.validate_study(config)
except InputError as e:
    raise WorkflowError(f"invalid study configuration: {e}") from None

MODELS = grid.model_ids(config)
METHODS = grid.methods(config)
NOISE = list(config["features"]["noise"])


wildcard_constraints:
    model="[a-z][a-z0-9_]*(\\+[a-z][a-z0-9_]*)?",
    method="hb|time",
    chunk="[0-9]{3}",
    x="noise|levels",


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


def sim_runtime(wildcards):
    """Runtime estimate [min] of one simulation job (for cluster schedulers)."""
    return 10 if wildcards.method == "hb" else 60


def all_outputs():
    return (
        [
            "results/features.parquet",
            "results/predictions.parquet",
            "results/model",
            "results/observability.csv",
            "results/observability.md",
            jobs.trend_path("noise"),
            jobs.trend_path("levels"),
            "results/figures/observability_vs_noise.png",
            "results/figures/observability_vs_levels.png",
        ]
        + confusion_files("csv")
        + confusion_files("png")
        + expand("results/figures/linearity/{model}.png", model=MODELS)
        # convergence gate (workflow/rules/convergence.smk)
        + convergence_outputs()
    )
