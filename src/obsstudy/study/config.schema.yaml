$schema: "https://json-schema.org/draft/2020-12/schema"
title: obsstudy study configuration
description: >
  The study definition (config.yaml, config/quick.yaml), and the one place
  where its defaults are written (the package reads them through
  obsstudy.study.config). Snakemake's validate checks this schema and fills in
  defaults; obsstudy.study.grid.validate_study then checks what a schema cannot
  express (model ids, parameter names and ranges of every grid point,
  force-design names). Keys of sweep and scaling without a default here keep
  those of obsstudy.physics.sweep.SweepSettings and
  obsstudy.physics.models.HysteresisScaling. Units: SI; force designs are
  departure ranges (rule blind) or multiples of the reference force p_ref
  (rule reference; see docs/workflow.md).
type: object
additionalProperties: false

$defs:
  positive:
    type: number
    exclusiveMinimum: 0
  nonneg:
    type: number
    minimum: 0
  grid_entry:
    description: >
      Scale factors of the model's default value (a list), or absolute values
      ({values: [...]}, SI units), or {scale: [...]}.
    oneOf:
      - type: array
        minItems: 1
        uniqueItems: true
        items: {$ref: "#/$defs/positive"}
      - type: object
        additionalProperties: false
        required: [scale]
        properties:
          scale:
            type: array
            minItems: 1
            uniqueItems: true
            items: {$ref: "#/$defs/positive"}
      - type: object
        additionalProperties: false
        required: [values]
        properties:
          values:
            type: array
            minItems: 1
            uniqueItems: true
            items: {type: number}
  param_grid:
    description: parameter name -> grid entry (cartesian product over parameters)
    type: object
    minProperties: 1
    propertyNames: {pattern: "^[A-Za-z][A-Za-z0-9_]*$"}
    additionalProperties: {$ref: "#/$defs/grid_entry"}
  force_range:
    description: "[lo, hi], 0 < lo < hi: departures (rule blind) or multiples of p_ref (rule reference)"
    type: array
    minItems: 2
    maxItems: 2
    items: {$ref: "#/$defs/positive"}
  design_set:
    type: object
    minProperties: 1
    propertyNames: {pattern: "^[A-Za-z][A-Za-z0-9_]*$"}
    additionalProperties: {$ref: "#/$defs/force_range"}
  class_weight:
    description: >
      'balanced': single models have fewer grid points than combinations; balancing
      serves the selection metric (balanced accuracy); null: unweighted
    enum: [balanced, null]
  model_id:
    type: string
    pattern: "^[a-z][a-z0-9_]*(\\+[a-z][a-z0-9_]*)?$"

properties:
  models:
    description: model ids of the study, or "all" (linear, 15 single nonlinearities, 44 combinations)
    default: all
    oneOf:
      - const: all
      - type: array
        minItems: 1
        uniqueItems: true
        items: {$ref: "#/$defs/model_id"}

  scaling:
    description: >
      hysteretic elements in combinations, relative to the host; omitted keys keep
      the defaults of obsstudy.physics.models.HysteresisScaling
    type: object
    additionalProperties: false
    default: {}
    properties:
      jenkins_stiffness_ratio: {$ref: "#/$defs/positive"}
      valanis_E0_ratio: {$ref: "#/$defs/positive"}
      valanis_Et_ratio: {$ref: "#/$defs/positive"}
      slip_ratio: {$ref: "#/$defs/positive"}

  grid:
    description: parameter grid per model (see docs/workflow.md, "Grid")
    type: object
    additionalProperties: false
    default: {}
    properties:
      combinations:
        description: which part's grid a combination inherits (its own entries take precedence)
        enum: [both, stiffness, damping, none]
        default: both
      default:
        description: grid applied to every model that has the parameter (e.g. c)
        type: object
        propertyNames: {pattern: "^[A-Za-z][A-Za-z0-9_]*$"}
        additionalProperties: {$ref: "#/$defs/grid_entry"}
        default: {}
      combination_default:
        description: grid applied to every combination that has the parameter, over grid.default
        type: object
        propertyNames: {pattern: "^[A-Za-z][A-Za-z0-9_]*$"}
        additionalProperties: {$ref: "#/$defs/grid_entry"}
        default: {}
      models:
        description: model id -> parameter grid
        type: object
        propertyNames: {$ref: "#/$defs/model_id"}
        additionalProperties: {$ref: "#/$defs/param_grid"}
        default: {}

  forces:
    description: >
      excitation design: levels per design; with rule blind, designs are ranges
      of the departure of a window's HB linearity plots from linear (obsstudy.study.windows),
      with rule reference, multiples of p_ref
    type: object
    additionalProperties: false
    default: {}
    properties:
      levels:
        description: force levels per design (level 0 = smallest)
        type: integer
        minimum: 3
        maximum: 100
        default: 10
      spacing: {enum: [log, linear], default: log}
      rule:
        description: >
          blind: every model's windows from one rule and one distribution
          (designs = departure ranges, span, draws and seed below); reference: designs
          are multiples of p_ref, optionally per model (forces.models)
        enum: [blind, reference]
        default: blind
      designs:
        $ref: "#/$defs/design_set"
        default: {onset: [0.02, 0.08], strong: [0.08, 0.4]}
      span:
        description: "rule blind: [lo, hi] decades of force of a window (drawn uniformly)"
        type: array
        minItems: 2
        maxItems: 2
        items: {type: number, exclusiveMinimum: 0, maximum: 6}
        default: [1.0, 1.5]
      draws:
        description: >
          rule blind: window draws per design; grid point i of every model uses
          draw i mod draws (a paired design: every label sees the same windows)
        type: integer
        minimum: 1
        maximum: 1000
        default: 9
      seed:
        description: "rule blind: seed of the window draws"
        type: integer
        minimum: 0
        default: 1
      reference:
        description: >
          rule reference: default: p_ref of the model at its default parameters
          (the same forces for every grid point); own: p_ref of each grid point
        enum: [default, own]
        default: default
      models:
        description: "rule reference: model id -> {design: [lo, hi]}, overriding forces.designs"
        type: object
        propertyNames: {$ref: "#/$defs/model_id"}
        additionalProperties: {$ref: "#/$defs/design_set"}
        default: {}

  test_set:
    description: >
      the independent test set the observability table is measured on
      (obsstudy.study.grid.test_points): per model, `sets` parameter sets drawn
      off the grid (each varied parameter uniformly in log within the range of its grid
      axis, linearly where the axis includes 0) with windows of rule blind drawn from
      their own stream; test set k of every model uses draw k (paired) and design k mod
      the number of designs (one window per set: every set is one independent experiment).
      Never used for training or model selection. 0: no test set (the table is then
      measured by grouped cross-validation).
    type: object
    additionalProperties: false
    default: {}
    properties:
      sets:
        description: test parameter sets per model (each one cluster of the recall interval)
        type: integer
        minimum: 0
        maximum: 1000
        default: 9
      seed:
        description: seed of the test set's parameter and window draws (not forces.seed)
        type: integer
        minimum: 0
        default: 2

  methods:
    type: array
    minItems: 1
    uniqueItems: true
    items: {enum: [hb, hb_paper, time]}
    default: [hb, hb_paper, time]

  sweep:
    description: swept-sine design (obsstudy.physics.sweep.SweepSettings; engine threads come from the job)
    type: object
    additionalProperties: false
    default: {}
    properties:
      points_per_cycle: {type: number, minimum: 8}
      lag: {$ref: "#/$defs/positive"}
      lag_rel: {$ref: "#/$defs/positive"}
      margin_bandwidths: {$ref: "#/$defs/positive"}
      margin_min: {type: number, minimum: 0, exclusiveMaximum: 1}
      band_ratio: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      settle_tau: {$ref: "#/$defs/positive"}
      max_cycles: {$ref: "#/$defs/positive"}
      band:
        oneOf:
          - type: "null"
          - type: array
            minItems: 2
            maxItems: 2
            items: {$ref: "#/$defs/positive"}
      duration:
        oneOf:
          - type: "null"
          - $ref: "#/$defs/positive"
      zeta_floor: {$ref: "#/$defs/positive"}
      jump_u_tol: {$ref: "#/$defs/positive"}
      jump_f_tol: {$ref: "#/$defs/positive"}
      hb_bias: {type: boolean}
      u_limit_factor: {$ref: "#/$defs/positive"}
      slowdown_max: {type: number, minimum: 1}

  convergence:
    description: >
      convergence gate of the swept sines (obsstudy.study.convergence): per model,
      the most nonlinear and the median grid point, the top levels of each force
      design, both sweeps, rerun with the step refined (points_per_cycle x
      step_factor) and with the rate refined (rate_factor x slower over the same
      band); tolerances on the relative deviations of u_amp and f_res
    type: object
    additionalProperties: false
    default: {}
    properties:
      enabled: {type: boolean, default: true}
      points: {description: grid points per model, type: integer, minimum: 1, default: 2}
      top_levels: {description: largest force levels per design, type: integer, minimum: 1, default: 3}
      step_factor: {description: points_per_cycle multiplier, type: number, exclusiveMinimum: 1, default: 4}
      rate_factor: {description: sweep duration multiplier, type: number, exclusiveMinimum: 1, default: 3}
      phases:
        description: >
          sweeps of the phase scan of a step row that fails its tolerance (the duration
          scaled so that the excitation phase at its f_res moves through one cycle; the
          row is judged on the phase means); 0: off
        type: integer
        minimum: 0
        default: 8
      roundoff:
        description: >
          relative force changes e of the round-off check: every swept-sine row with a
          jump (status ok) rerun with its force x (1 + e); a row splits where that moves
          it by more than tol_step (two coexisting responses, round-off picks which);
          []: off
        type: array
        items: {type: number, exclusiveMinimum: -1.0e-6, exclusiveMaximum: 1.0e-6, not: {const: 0}}
        default: [1.0e-12, -1.0e-12]
      tol_step:
        description: step refinement, at every level (jumps included)
        type: object
        additionalProperties: false
        default: {}
        properties:
          u: {$ref: "#/$defs/positive", default: 0.005}
          f: {$ref: "#/$defs/positive", default: 0.001}
      tol_rate:
        description: rate refinement, away from jumps (at jumps recorded, not gated)
        type: object
        additionalProperties: false
        default: {}
        properties:
          u: {$ref: "#/$defs/positive", default: 0.01}
          f: {$ref: "#/$defs/positive", default: 0.003}

  chunk_size:
    description: parameter sets per simulation job (one number, or per method)
    default: {hb: 64, hb_paper: 64, time: 8}
    oneOf:
      - type: integer
        minimum: 1
      - type: object
        additionalProperties: false
        minProperties: 1
        properties:
          hb: {type: integer, minimum: 1}
          hb_paper: {type: integer, minimum: 1}
          time: {type: integer, minimum: 1}

  features:
    description: measurement model of the features (obsstudy.learn.features.build_features)
    type: object
    additionalProperties: false
    default: {}
    properties:
      noise:
        description: relative standard deviations of the measured force and amplitude
        type: array
        minItems: 1
        uniqueItems: true
        items: {$ref: "#/$defs/nonneg"}
        default: [0.0, 0.01, 0.03]
      freq_noise_ratio:
        description: frequency noise as a fraction of the amplitude noise
        $ref: "#/$defs/nonneg"
        default: 0.1
      n_levels:
        description: numbers of force levels the classifier sees (each <= forces.levels)
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: integer, minimum: 3}
        default: [4, 7, 10]
      replicates:
        description: noise draws per curve and noise level
        type: integer
        minimum: 1
        default: 1
      offset_noise_ratio:
        description: "noise of the measured offset u_mean / u_amp (additive, std noise x ratio; obsstudy.learn.techniques)"
        $ref: "#/$defs/nonneg"
        default: 0.1
      harmonic_noise_ratio:
        description: "noise floor of the measured harmonics U2 / U1, U3 / U1 (complex additive, std noise x ratio)"
        $ref: "#/$defs/nonneg"
        default: 0.1
      force_state_noise_ratio:
        description: "noise of the force-state snapshot u, v, r (additive, std noise x ratio x the cycle's max |u|, |v|, |r|)"
        $ref: "#/$defs/nonneg"
        default: 1.0

  techniques:
    description: "measurements the classifier may use, one observability table each (obsstudy.learn.techniques.TECHNIQUES): plot = the linearity plots (the paper); offset, harmonics, force_state add one measurement to them; all = every measurement (swept sine only)"
    type: array
    minItems: 1
    uniqueItems: true
    items: {enum: [plot, offset, harmonics, force_state, all]}
    default: [plot, offset, harmonics, force_state, all]

  classifier:
    description: classifier candidates and cross-validation (obsstudy.learn.classify.fit_evaluate)
    type: object
    additionalProperties: false
    default: {}
    properties:
      candidates:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [hgb, logreg, extra_trees]}
        default: [hgb, logreg]
      folds: {type: integer, minimum: 2, default: 5}
      seeds:
        description: >
          repeated cross-validations of the chosen candidate (seed, seed + 1, ...): stability
          of the verdicts; the headline verdict is the majority
        type: integer
        minimum: 1
        default: 5
      max_train_rows:
        description: training rows per fit (a random subsample above it)
        type: integer
        minimum: 100
        default: 60000
      threads:
        description: >
          BLAS/OpenMP threads per fit; HistGradientBoosting's OpenMP loops slow down
          by an order of magnitude on an oversubscribed machine (snakemake -j2 on 2 cores)
        type: integer
        minimum: 1
        default: 1
      hgb:
        description: >
          HistGradientBoostingClassifier; l2_regularization keeps the multinomial Newton
          steps finite on separable classes (without it the 60-class fit diverges)
        type: object
        additionalProperties: false
        default: {}
        properties:
          max_iter: {type: integer, minimum: 1, default: 60}
          learning_rate: {$ref: "#/$defs/positive", default: 0.1}
          max_leaf_nodes: {type: integer, minimum: 2, default: 15}
          min_samples_leaf: {type: integer, minimum: 1, default: 20}
          l2_regularization: {$ref: "#/$defs/nonneg", default: 1.0}
          n_iter_no_change: {type: integer, minimum: 1, default: 8}
          class_weight: {$ref: "#/$defs/class_weight", default: balanced}
      logreg:
        description: LogisticRegression (multinomial)
        type: object
        additionalProperties: false
        default: {}
        properties:
          C: {$ref: "#/$defs/positive", default: 1.0}
          max_iter: {type: integer, minimum: 1, default: 150}
          class_weight: {$ref: "#/$defs/class_weight", default: balanced}
      extra_trees:
        description: >
          ExtraTreesClassifier; max_leaf_nodes bounds memory (every node stores one
          value per class); n_jobs: default classifier.threads
        type: object
        additionalProperties: false
        default: {}
        properties:
          n_estimators: {type: integer, minimum: 1, default: 100}
          min_samples_leaf: {type: integer, minimum: 1, default: 2}
          max_leaf_nodes: {type: integer, minimum: 2, default: 1000}
          n_jobs: {type: integer, minimum: 1}
          class_weight: {$ref: "#/$defs/class_weight", default: balanced}

  verdict:
    description: >
      measured verdict (obsstudy.learn.observability): possible iff the lower bound of
      recall (trials, clustered interval) >= recall_lower, precision >= 0.5 and the
      calibrated detection power >= detectability (nonlinear models), at the reference
      condition noise / n_levels / design; the majority over classifier.seeds
    type: object
    additionalProperties: false
    default: {}
    properties:
      recall_lower: {type: number, minimum: 0, maximum: 1, default: 0.5}
      precision:
        description: share of the predictions of the id that are right
        type: number
        minimum: 0
        maximum: 1
        default: 0.5
      detectability: {type: number, minimum: 0, maximum: 1, default: 0.9}
      confidence: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.95}
      equivalence_share:
        description: share of a label's noise-free curves duplicated in another label for "indistinguishable"
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.9
      bootstrap:
        description: cluster-bootstrap resamples of the recall interval
        type: integer
        minimum: 100
        default: 2000
      false_alarm:
        description: false-alarm rate of the calibrated detection test on linear curves
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.05
      calibration_trials:
        description: least number of linear trials behind each detection threshold
        type: integer
        minimum: 20
        default: 2000
      detection_replicates:
        description: noise draws per experiment for the detection power
        type: integer
        minimum: 1
        default: 20
      noise:
        description: "reference noise level: null = lowest present, 'all' = pooled, or a value"
        default: null
        oneOf:
          - type: "null"
          - const: all
          - $ref: "#/$defs/nonneg"
      n_levels:
        description: "reference number of levels: null = largest present, 'all', or a value"
        default: null
        oneOf:
          - type: "null"
          - const: all
          - {type: integer, minimum: 3}
      design:
        description: "reference force design: 'all' = pooled, or a design name"
        type: string
        default: all

  paper_table:
    description: the paper's Table 2 verdicts (CSV model,paper_verdict,paper_row,note)
    type: string
    default: workflow/resources/paper_table2.csv

  seed:
    type: integer
    minimum: 0
    default: 20050101

  debug:
    description: fault injection for testing failure reporting (docs/cluster.md)
    type: object
    properties:
      fail_job:
        description: "MODEL/METHOD/CHUNK of one simulation job that raises an error when it runs"
        type: string
    additionalProperties: false
