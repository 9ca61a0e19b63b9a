#!/usr/bin/env bash
# Snakemake runs this once in the freshly created conda environment of
# obsstudy.yaml (`--sdm conda`), with Snakemake's working directory as the
# current directory. Snakemake copies the environment file under its conda
# prefix before `conda env create`, so a relative path in a pip section would
# resolve against that copy; the working directory is the one fixed point: the
# repository root, whose package is installed here (dependencies: obsstudy.yaml).
set -euo pipefail
if ! grep -qs '^name = "obsstudy"' pyproject.toml; then
    echo "obsstudy.post-deploy.sh: no obsstudy pyproject.toml in $PWD:" \
        "run snakemake from the repository root" >&2
    exit 1
fi
python -m pip install --quiet --no-deps -e .
