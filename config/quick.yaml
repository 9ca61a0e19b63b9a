# obsstudy: the quick study (CI and first tries; about 6 min with snakemake -j2, docs/workflow.md Performance).
#   snakemake -j2 --configfile config/quick.yaml
# Merged over config.yaml (Snakemake deep-merges --configfile over the
# configfile directive): keys not given here keep the default study's values.
# Same pipeline, every stage and artifact; 8 models, 3 grid points each.

models:
  - linear
  - cubic_hardening
  - cubic_softening
  - quadratic_damping
  - coulomb_friction
  - elasto_slip
  - clearance
  - cubic_hardening+quadratic_damping

grid:
  combinations: stiffness       # the combination varies its stiffness part only
  default:
    c: [1.0]
  models:
    linear:            {k: [1.0], c: [0.75, 1.0, 1.5]}
    cubic_hardening:   {knl: [0.5, 1.0, 2.0]}
    cubic_softening:   {knl: [0.5, 1.0, 1.5], c: [1.0]}
    quadratic_damping: {cnl: [0.5, 1.0, 2.0]}
    coulomb_friction:  {Fc: [0.5, 1.0, 2.0]}
    elasto_slip:       {Nf: [0.5, 1.0, 2.0]}
    clearance:         {b: [0.5, 1.0, 2.0]}

forces:
  levels: 7

test_set:
  sets: 3                       # per model: one cluster each (the default study: 9)

methods: [hb, hb_paper, time]

# the default study's sweep settings (sweep:), so that the quick study's plots pass
# the same convergence gate (results/convergence.csv)

chunk_size: {hb: 64, hb_paper: 64, time: 3}

features:
  noise: [0.0, 0.01]
  n_levels: [4, 7]
  replicates: 1

classifier:
  candidates: [hgb, logreg]
  folds: 3
  hgb: {max_iter: 60}
