# Software of every rule. The rules call the obsstudy package, which must be
# installed in the environment that runs them (pip install -e . from the
# repository root, see README.md); with --sdm conda, install it into this
# environment the same way.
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
