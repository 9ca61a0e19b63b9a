# obsstudy: the default study (all 60 model ids, both methods).
# Schema with every key, type and default: src/obsstudy/study/config.schema.yaml.
# Meaning of the keys and of the outputs: docs/workflow.md.
# Run: snakemake -j2            (quick version: snakemake -j2 --configfile config/quick.yaml)

# linear, the 15 single nonlinearities and the 44 STIFFNESS+DAMPING combinations
models: all

# hysteretic elements put into a stiffness host (combinations); models.HysteresisScaling
scaling:
  jenkins_stiffness_ratio: 0.8            # k1_es / k_ref (paper: k1/k0 = 80/100)
  valanis_E0_ratio: 3.6666666666666665    # E0 / k_ref (paper: 2.2e6/6e5)
  valanis_Et_ratio: 0.23333333333333334   # Et / k_ref (paper: 1.4e5/6e5)
  slip_ratio: 0.5                          # slip displacement / u_ref of the host

# Parameter grid: per model, lists of scale factors of the default value
# (or {values: [...]} in SI units); cartesian product over the parameters.
# The grid spans what changes a normalised linearity plot: the damping ratio
# (c) and, where the law has one, its shape group (a stiffness ratio, the
# preload or asymmetry ratio, arctan's alpha beta / k); a parameter that only
# rescales the plot (a stop's b, a cubic knl, a friction force) is listed
# where the law has no shape group, and then acts as independent window draws
# (the blind design places every window by its departure from linear, not
# by the parameter). Combinations: the damping element's strength relative to its
# host (x 0.1, 0.3, 1 of the default) x the same c. Every model id has 9
# parameter sets (9 independent clusters for its interval: with 3 the
# clustered lower bound could never pass, docs/analysis.md section 9).
grid:
  combinations: damping
  default:
    c: [1.5, 2.5, 4.0]          # viscous damping 0.8 N s/m (elasto-slip: 1.0) x 1.5, 2.5, 4: zeta 0.6-1.7 %
  models:
    linear:                     {k: [0.8, 1.0, 1.25]}           # scale only
    piecewise_linear:           {k2: [0.5, 1.0, 2.0]}           # k2 / k1
    preloaded_piecewise_linear: {b: [0.5, 1.0, 1.5]}            # preload b / g (needs b < g)
    bilinear:                   {k2: [0.5, 1.0, 1.5]}           # k2 / k1
    bilinear_offset:            {k2: [0.5, 1.0, 2.0]}           # k2 / k1
    clearance:                  {b: [0.5, 1.0, 2.0]}            # scale only
    offcenter_clearance:        {g: [0.5, 1.0, 1.5]}            # asymmetry g / b
    saturation:                 {k2: {values: [0.0, 1000.0, 2500.0]}}  # k2 / k1 after saturation
    cubic_softening:            {knl: [0.5, 1.0, 2.0]}          # scale only
    cubic_hardening:            {knl: [0.5, 1.0, 2.0]}          # scale only
    arctan_pos:                 {alpha: [1.0, 10.0, 50.0]}      # alpha beta / k
    arctan_neg:                 {alpha: [1.0, 10.0, 50.0]}      # k + alpha beta > 0 up to 150
    quadratic_damping:          {cnl: [0.1, 0.3, 1.0]}          # scale only; in combinations: strength
    coulomb_friction:           {Fc: [0.1, 0.3, 1.0]}
    elasto_slip:                {Nf: [0.1, 0.3, 1.0]}           # slip force mu Nf
    valanis:                    {sigma0: [0.1, 0.3, 1.0]}

# Excitation: the blind design (obsstudy.study.windows). No model has a force
# window of its own: per grid point and design, a window of `span` decades
# (drawn uniformly) across which the HB linearity plots depart from linear
# ones by D = |change of ln f_res| + |change of ln(u/p)|, D drawn log-uniformly
# from the design's range (onset: plots that just bend, 2-8 %; strong: 8-40 %),
# the window nearest the model's linear regime; `levels` forces across it. The
# same draws for all 60 ids (paired); they are recorded in the rows (window_*)
# and checked (results/leakage.csv).
forces:
  levels: 10
  spacing: log
  rule: blind
  designs:
    onset: [0.02, 0.08]
    strong: [0.08, 0.4]
  span: [1.0, 1.5]
  draws: 9          # grid point i of every model takes draw i mod 9: a paired design, 9 windows per id
  seed: 1

# The independent test set the observability table is measured on: per model 9
# parameter sets drawn off the grid (each varied parameter uniformly in log within
# its grid axis' range) with windows from their own draws (seed 2, not forces.seed),
# one design each (set k: design k mod 2); never used for training or selection.
test_set:
  sets: 9
  seed: 2

# hb: harmonic balance with the bias term; hb_paper: the paper's HB (first order about
# zero, no bias term); time: up and down swept sines
methods: [hb, hb_paper, time]

# swept-sine design (obsstudy.physics.sweep.SweepSettings); omitted keys keep its (converged)
# defaults. The study sweeps 3-10x faster than those: amplitudes within about 1 %
# and resonance frequencies within 0.3 % of a 3x slower sweep (the convergence gate,
# results/convergence.csv), with the same bias on every force level of a linear system.
# A resonance steeper than a linear one (near the cusp of a hardening or softening
# response) is swept up to sweep.slowdown_max times slower (sweep.tracking).
sweep:
  lag: 0.15                     # peak lag in half-bandwidths zeta f (default 0.05)
  lag_rel: 0.001                # and relative to f (default 2e-4)
  points_per_cycle: 40          # RK4 steps per period of the fastest motion (the default; 24 moved
                                # the up-sweep jump of cubic_hardening by 0.4 % in f_res: the gate failed)
  max_cycles: 100000            # cap on excitation cycles per simulation (default 4e5)

# convergence gate (results/convergence*.csv; obsstudy.study.convergence): per model the
# most nonlinear and the median grid point, the top 3 levels of each design, both sweeps,
# rerun with a 4x finer step and a 3x slower rate; and every jump row rerun with its force
# x (1 +- 1e-12): rows decided by round-off (two coexisting responses) are counted; tolerances,
# sample size and perturbations (defaults used here): src/obsstudy/study/config.schema.yaml,
# section convergence
convergence: {}

# parameter sets per simulation job
chunk_size: {hb: 64, hb_paper: 64, time: 36}   # one job per model and method (job start-up dominated smaller chunks)

# measurement model of the features
features:
  noise: [0.0, 0.01, 0.03]      # relative std of measured force and amplitude
  freq_noise_ratio: 0.1         # frequency noise = 0.1 x amplitude noise
  n_levels: [4, 7, 10]          # levels seen by the classifier, as in real GVTs
  replicates: 1                 # noise draws per curve and noise level

# classifier: best of the candidates by cross-validation grouped by parameter set
# (joined with every parameter set whose noise-free curves duplicate its own)
classifier:
  candidates: [extra_trees, logreg]   # hgb: similar accuracy, 5-10x slower at 60 classes
  folds: 5
  max_train_rows: 60000

# measured verdict: "possible" iff the lower bound of recall (trials clustered by CV group)
# >= recall_lower, precision >= 0.5 and (nonlinear models) the calibrated detection power
# >= detectability, at the reference condition; majority over classifier.seeds
verdict:
  recall_lower: 0.5
  detectability: 0.9
  confidence: 0.95
  noise: 0.01                   # the headline: a realistic 1 % measurement noise (null: the lowest level)
  n_levels: null                # null: the largest number of levels
  design: all                   # pool the force designs (per-design verdicts in the table)

paper_table: workflow/resources/paper_table2.csv
seed: 20050101
