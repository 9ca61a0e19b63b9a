"""Learning: features of normalised linearity plots, the classifier, the
observability verdicts and the classification of measured plots. Uses the
model catalogue (``physics.models``) and nothing else of the physics."""
