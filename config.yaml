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
# Single models: 5 values of the nonlinearity parameter x 3 of c (15 sets);
# combinations: their stiffness part's 5 values at the default c (5 sets; the
# damping part at its default), within the 20-minute budget of the study.
grid:
  combinations: stiffness
  default:
    c: [0.5, 1.0, 2.0]          # viscous damping 0.8 N s/m (elasto-slip: 1.0) x 0.5, 1, 2
  combination_default:
    c: [1.0]
  models:
    linear:                     {k: [0.8, 1.0, 1.25], c: [0.5, 0.75, 1.0, 1.5, 2.0]}
    piecewise_linear:           {b: [0.5, 0.7, 1.0, 1.4, 2.0]}
    preloaded_piecewise_linear: {b: [0.5, 0.75, 1.0, 1.25, 1.5]}   # needs b < g = 0.1 m
    bilinear:                   {k2: [0.5, 0.75, 1.0, 1.25, 1.5]}
    bilinear_offset:            {b: [0.5, 0.7, 1.0, 1.4, 2.0]}
    clearance:                  {b: [0.5, 0.7, 1.0, 1.4, 2.0]}
    offcenter_clearance:        {g: [0.5, 0.75, 1.0, 1.25, 1.5]}
    saturation:                 {b: [0.5, 0.7, 1.0, 1.4, 2.0]}
    cubic_softening:            {knl: [0.5, 0.75, 1.0, 1.25, 1.5], c: [0.75, 1.0, 2.0]}  # below the fold (see forces)
    cubic_hardening:            {knl: [0.5, 0.7, 1.0, 1.4, 2.0]}
    arctan_pos:                 {alpha: [1.0, 3.0, 10.0, 25.0, 50.0]}  # paper's alpha = 1 barely shows
    arctan_neg:                 {alpha: [1.0, 3.0, 10.0, 25.0, 50.0]}  # k + alpha beta > 0 up to 150
    quadratic_damping:          {cnl: [0.5, 0.7, 1.0, 1.4, 2.0]}
    coulomb_friction:           {Fc: [0.5, 0.7, 1.0, 1.4, 2.0]}
    elasto_slip:                {Nf: [0.5, 0.7, 1.0, 1.4, 2.0]}       # slip force mu Nf
    valanis:                    {sigma0: [0.5, 0.7, 1.0, 1.4, 2.0]}
    # softening combinations: the same absolute forces must stay below every grid
    # point's fold; less damping (cnl x 0.5) or a later slip (Nf, sigma0 x 2)
    # lowers the maximum phase-resonance force below the design's top force;
    # c x 0.5 does too, so these keep c at its default (own entry)
    cubic_softening+quadratic_damping: {c: [1.0], cnl: [1.0, 1.5, 2.0]}
    cubic_softening+coulomb_friction:  {c: [1.0]}
    cubic_softening+elasto_slip:       {c: [1.0], Nf: [0.5, 0.75, 1.0]}
    cubic_softening+valanis:           {c: [1.0], sigma0: [0.5, 0.75, 1.0]}

# Excitation: `levels` forces per design, from lo*p_ref to hi*p_ref, where
# p_ref = HB phase-resonance force at the model's characteristic amplitude u_ref.
forces:
  levels: 10
  spacing: log
  reference: default            # p_ref of the default parameters: same forces on every grid point
  designs:
    low: [0.05, 1.0]
    high: [0.25, 5.0]
  models:
    # softening cubic: the backbone folds at A = 1.15 u_ref (keq = 0) and the
    # potential barrier is at u_ref; keep the top force well below the maximum
    # phase-resonance force (1.15 p_ref at default knl, less for knl x 1.5)
    cubic_softening: {low: [0.02, 0.3], high: [0.1, 0.6]}
    # with Coulomb friction the window is between the stick limit 4 Fc/pi
    # (0.52 p_ref) and the fold (1.07 p_ref at the default knl, 0.98 at x 1.5)
    cubic_softening+coulomb_friction: {low: [0.55, 0.8], high: [0.6, 0.95]}
    # p_ref = 8 Fc/pi: 4 Fc/pi = 0.5 p_ref is the stick limit; the low design
    # starts below it, the high design is viscous-dominated (friction adds
    # 33 % to 3 % of c). Combinations with friction (stick limit 0.1-0.5 of
    # their p_ref) inherit this range unless their stiffness part has one.
    coulomb_friction: {low: [0.4, 5.0], high: [2.0, 20.0]}
    # u_ref = mu Nf / k1 is the onset of slip (linear below it)
    elasto_slip: {low: [0.5, 8.0], high: [4.0, 40.0]}
    # no contact below A = b: start where the stops act
    clearance: {low: [0.2, 2.0], high: [1.0, 20.0]}
    offcenter_clearance: {low: [0.2, 2.0], high: [1.0, 20.0]}

methods: [hb, time]

# swept-sine design (obsstudy.physics.sweep.SweepSettings); omitted keys keep its (converged)
# defaults. The study sweeps 3-10x faster than those: amplitudes within about 1 %
# and resonance frequencies within 0.3 % of the converged sweeps (measured on linear,
# cubic, clearance, quadratic-damping, Coulomb and elasto-slip models), with the
# same bias on every force level of a linear system.
sweep:
  lag: 0.15                     # peak lag in half-bandwidths zeta f (default 0.05)
  lag_rel: 0.001                # and relative to f (default 2e-4)
  points_per_cycle: 40          # RK4 steps per period of the fastest motion (the default; 24 moved
                                # the up-sweep jump of cubic_hardening by 0.4 % in f_res: the gate failed)
  max_cycles: 100000            # cap on excitation cycles per simulation (default 4e5)

# convergence gate (results/convergence*.csv; obsstudy.study.convergence): per model the
# most nonlinear and the median grid point, the top 3 levels of each design, both sweeps,
# rerun with a 4x finer step and a 3x slower rate; tolerances and sample size (defaults
# used here): src/obsstudy/study/config.schema.yaml, section convergence
convergence: {}

# parameter sets per simulation job
chunk_size: {hb: 64, time: 9}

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
  noise: null                   # null: the lowest noise level
  n_levels: null                # null: the largest number of levels
  design: all                   # pool the force designs (per-design verdicts in the table)

paper_table: workflow/resources/paper_table2.csv
seed: 20050101
