# Software of every rule (`conda:` directive), for `snakemake --sdm conda`.
# The rules call the obsstudy package: obsstudy.post-deploy.sh, next to this
# file, installs it (editable, without dependencies) into the new environment
# from the repository root, which must be Snakemake's working directory (run
# snakemake from the root, as the README does). The dependencies below are
# pyproject.toml's, except snakemake itself (the host's runs the jobs).
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python >=3.11
  - numpy >=1.26
  - scipy >=1.11
  - numba >=0.59
  - pandas >=2.1
  - pyarrow >=14
  - matplotlib >=3.8
  - scikit-learn >=1.4
  - pyyaml >=6
  - jsonschema >=4
  - pip
