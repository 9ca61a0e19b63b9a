"""obsstudy: observability of structural nonlinearities in linearity plots.

Single-degree-of-freedom oscillator models (``models``), harmonic balance
(``hb``), a batched swept-sine time engine (``engine``), linearity-plot
extraction and the study pipeline. SI units throughout.
"""

__version__ = "0.1.0"
