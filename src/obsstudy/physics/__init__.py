"""Physics: force laws, the model catalogue, harmonic balance, the swept-sine
engine and its automatic design, and the linearity-plot rows of a batch."""
