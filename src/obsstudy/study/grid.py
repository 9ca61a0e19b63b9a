"""Study grid: from the study configuration to simulation batches.

The study configuration (``config.yaml``, schema and defaults:
:mod:`obsstudy.study.config`) names the models, a parameter grid per model,
the force designs and the job size. This module turns it into the model's
grid table (:func:`table`, the file ``results/grid/ID.json``) and the work of
one simulation job (:func:`batch`, read from that table), and checks what a
JSON schema cannot express (model ids, parameter names, parameter ranges of
every grid point). Keys missing from a configuration take the schema's
defaults (:func:`obsstudy.study.config.setting`).

Grid. For a model, the grid is the cartesian product of one list per varied
parameter. A list of numbers is a list of *scale factors* of the model's
default value; ``{values: [...]}`` gives absolute values [SI units]. The
lists come from, in increasing precedence:

1. ``grid.default`` (for the parameters the model has, e.g. ``c``), for a
   combination then ``grid.combination_default`` (e.g. a coarser ``c``);
2. for a combination ``STIFFNESS+DAMPING`` without its own entry for a
   parameter: the entries of its parts (``grid.combinations``: ``both``,
   ``stiffness``, ``damping`` or ``none``); a damping part contributes only
   the parameters it adds to the host (e.g. ``cnl``, ``Fc``, the slider's
   ``Nf``), renamed as in the combination (elasto-slip ``k1`` -> ``k1_es``);
3. ``grid.models.ID``.

Grid points are numbered in product order (parameters in the model's
definition order, first parameter slowest); ``chunk_size`` consecutive points
form one simulation job. The ids are stable: the point index and the
parameter hash (:func:`obsstudy.models.param_id`) depend only on the
configuration.

Forces. ``forces.rule: blind`` (the default): every model gets its windows
from one rule and the same draws (:mod:`obsstudy.study.windows`): per grid
point and design ``NAME: [d_lo, d_hi]`` a window of ``forces.span`` decades
across which the HB linearity plots depart from linear by a drawn amount in
[d_lo, d_hi] (grid point i takes draw i mod ``forces.draws``), with
``forces.levels`` force amplitudes across it (log or linear spacing); no
per-model choice. ``forces.rule: reference``: each force design
``NAME: [lo, hi]`` gives the levels from ``lo * p_ref`` to ``hi * p_ref``,
with ``p_ref`` computed once per model at its default parameters
(``forces.reference: default``) or per grid point (``own``), and per-model
ranges (``forces.models.ID.NAME``) override the global ones (a combination
without its own entry takes its stiffness part's, else its damping
part's). ``p_ref`` [N] is the harmonic-balance phase-resonance force that
holds the model at its characteristic amplitude ``u_ref``
(``Model.u_ref``); under both rules the rows record ``force_factor`` =
p_amp / p_ref.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..io import METHODS
from ..physics import models as mdl
from .config import setting

INHERIT = ("both", "stiffness", "damping", "none")


class ConfigError(InputError):
    """Invalid study configuration; the message names the key, the value and what is allowed."""


# --------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------


def model_ids(config: Mapping) -> list[str]:
    """The study's model ids in configuration order ("all": ``models.ALL_IDS``)."""
    ids = setting(config, "models")
    if ids == "all":
        return list(mdl.ALL_IDS)
    if isinstance(ids, str):
        ids = [ids]
    return list(dict.fromkeys(ids))


def scaling(config: Mapping) -> mdl.HysteresisScaling:
    """The hysteretic-element scaling of combinations (``config.scaling``)."""
    return mdl.HysteresisScaling(**dict(setting(config, "scaling") or {}))


def methods(config: Mapping) -> list[str]:
    """The study's simulation methods (``config.methods``, a subset of ``METHODS``)."""
    return list(setting(config, "methods"))


def _allowed_ids() -> str:
    return (
        f"{', '.join(mdl.SINGLE)} or STIFFNESS+DAMPING with STIFFNESS in "
        f"{{{', '.join(mdl.STIFFNESS_IDS)}}} and DAMPING in {{{', '.join(mdl.DAMPING_IDS)}}}"
    )


def _suggest(word: str, choices: Sequence[str]) -> str:
    close = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_model_id(key: str, model_id: Any) -> str:
    """Return ``model_id`` if it is a catalogue id, else raise ConfigError naming ``key``."""
    if isinstance(model_id, str):
        try:
            mdl.definition(model_id)
            return model_id
        except mdl.ModelError:
            pass
    raise ConfigError(
        f"config key {key}: unknown model id {model_id!r}"
        f"{_suggest(model_id, mdl.ALL_IDS)}; allowed: {_allowed_ids()}"
    )


def _definition(config: Mapping, model_id: str) -> mdl.ModelDef:
    return mdl.definition(model_id, scaling(config))


def default_params(config: Mapping, model_id: str) -> dict[str, float]:
    """Default parameter values of ``model_id`` under the configured scaling."""
    return {p.name: p.default for p in _definition(config, model_id).params}


def _entry(key: str, value: Any) -> tuple[str, tuple[float, ...]]:
    """A grid entry as ('scale' | 'values', numbers)."""
    if isinstance(value, Mapping):
        kind, nums = next(iter(value.items())) if len(value) == 1 else (None, None)
        if kind not in ("scale", "values"):
            raise ConfigError(
                f"config key {key}: expected a list of scale factors, "
                f"{{scale: [...]}} or {{values: [...]}}, got {value!r}"
            )
        value = nums
    else:
        kind = "scale"
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or not value:
        raise ConfigError(f"config key {key}: expected a non-empty list of numbers, got {value!r}")
    out = []
    for x in value:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise ConfigError(f"config key {key}: grid values must be finite numbers, got {x!r}")
        if kind == "scale" and x <= 0:
            raise ConfigError(f"config key {key}: scale factors must be > 0, got {x!r}")
        out.append(float(x))
    if len(set(out)) != len(out):
        raise ConfigError(f"config key {key}: repeated grid value in {value!r}")
    return kind, tuple(out)


def _combination_rename(config: Mapping, model_id: str) -> dict[str, str]:
    """Damping-part parameter name -> name in the combination (its added parameters)."""
    sid, did = model_id.split("+")
    sdef, ddef = mdl.SINGLE[sid], mdl.SINGLE[did]
    names = [p.name for p in _definition(config, model_id).params]
    added = names[len(sdef.params) :]
    return dict(zip(ddef.extra, added))


# --------------------------------------------------------------------------
# grid
# --------------------------------------------------------------------------


def grid_sources(config: Mapping, model_id: str) -> dict[str, tuple[str, Any]]:
    """Parameter -> (config key it came from, raw grid entry), in definition order."""
    d = _definition(config, model_id)
    names = [p.name for p in d.params]
    per_model = setting(config, "grid", "models") or {}
    src: dict[str, tuple[str, Any]] = {}
    for p, v in (setting(config, "grid", "default") or {}).items():
        if p in names:
            src[p] = (f"grid.default.{p}", v)
    if d.family == "combination":
        for p, v in (setting(config, "grid", "combination_default") or {}).items():
            if p in names:
                src[p] = (f"grid.combination_default.{p}", v)
        inherit = setting(config, "grid", "combinations")
        sid, did = model_id.split("+")
        if inherit in ("both", "damping"):
            rename = _combination_rename(config, model_id)
            for p, v in (per_model.get(did) or {}).items():
                if p in rename:
                    src[rename[p]] = (f"grid.models.{did}.{p}", v)
        if inherit in ("both", "stiffness"):
            for p, v in (per_model.get(sid) or {}).items():
                if p in names:
                    src[p] = (f"grid.models.{sid}.{p}", v)
    for p, v in (per_model.get(model_id) or {}).items():
        src[p] = (f"grid.models.{model_id}.{p}", v)
    return {p: src[p] for p in names if p in src} | {p: s for p, s in src.items() if p not in names}


def grid_spec(config: Mapping, model_id: str) -> dict[str, tuple[str, tuple[float, ...]]]:
    """Parameter -> ('scale' | 'values', numbers) of the model's grid."""
    return {p: _entry(key, v) for p, (key, v) in grid_sources(config, model_id).items()}


@dataclass(frozen=True)
class GridPoint:
    """One parameter set of a model's grid.

    index: position in the model's grid (product order); coords: parameter ->
    grid coordinate (scale factor, or the value for ``values`` entries);
    params: the varied parameters' values [SI]; param_id: hash of the full
    parameter set (``models.param_id``); split: ``train`` (a grid point) or
    ``test`` (a point of the independent test set, :func:`test_points`).
    """

    index: int
    coords: dict
    params: dict
    param_id: str
    split: str = "train"

    @property
    def coords_json(self) -> str:
        return json.dumps(self.coords, sort_keys=True)


def grid_points(config: Mapping, model_id: str) -> list[GridPoint]:
    """All grid points of ``model_id`` (validated models), in product order."""
    spec = grid_spec(config, model_id)
    base = default_params(config, model_id)
    sc = scaling(config)
    names = list(spec)
    axes = [spec[p][1] for p in names]
    points = []
    for i, combo in enumerate(itertools.product(*axes)):
        coords = dict(zip(names, combo))
        params = {p: (base[p] * x if spec[p][0] == "scale" else x) for p, x in coords.items()}
        model = mdl.get_model(model_id, params, sc)
        points.append(GridPoint(i, coords, params, model.param_id))
    return points


#: the splits of the study's parameter sets (rows ``split``)
SPLITS = ("train", "test")


def test_points(config: Mapping, model_id: str) -> list[GridPoint]:
    """The model's independent test set (``test_set``): ``sets`` points off the grid.

    Test set k draws, from ``default_rng([test_set.seed, k])`` (the same
    numbers for every model), one uniform number per varied parameter and
    maps it into the range of that parameter's grid axis: log-uniformly if
    the axis is positive, linearly if it includes 0. Indices continue the
    grid's (``len(grid_points)`` + k); ``split`` is ``test``. A model whose
    grid varies nothing has no test set (its points would be the grid's).
    """
    n = int(setting(config, "test_set", "sets"))
    spec = grid_spec(config, model_id)
    if n == 0 or all(len(set(axis)) < 2 for _, axis in spec.values()):
        return []
    base = default_params(config, model_id)
    sc = scaling(config)
    n_grid = math.prod(len(v[1]) for v in spec.values()) if spec else 1
    seed = int(setting(config, "test_set", "seed"))
    points = []
    for k in range(n):
        u = np.random.default_rng([seed, k]).uniform(size=len(spec))
        coords = {}
        for (p, (_kind, axis)), uk in zip(spec.items(), u):
            lo, hi = min(axis), max(axis)
            x = lo * (hi / lo) ** uk if lo > 0 else lo + (hi - lo) * uk
            coords[p] = float(x)
        params = {p: (base[p] * x if spec[p][0] == "scale" else x) for p, x in coords.items()}
        model = mdl.get_model(model_id, params, sc)
        points.append(GridPoint(n_grid + k, coords, params, model.param_id, "test"))
    return points


def study_points(config: Mapping, model_id: str) -> list[GridPoint]:
    """The grid points, then the test set's (:func:`test_points`)."""
    return grid_points(config, model_id) + test_points(config, model_id)


#: grid parameters that are not a nonlinearity's strength (leave-one-strength-out)
NOT_STRENGTH = ("c",)


def strength_rank(config: Mapping, model_id: str, point: GridPoint) -> int:
    """Rank (0 = smallest) of a grid point on the model's strength axis: the first varied
    parameter not in :data:`NOT_STRENGTH` (the nonlinearity's strength or shape group,
    for a combination its damping element's strength); -1 for a test point or a model
    without such an axis."""
    if point.split == "test":
        return -1
    for p, (_, axis) in grid_spec(config, model_id).items():
        if p not in NOT_STRENGTH and len(set(axis)) > 1:
            return sorted(set(axis)).index(point.coords[p])
    return -1


def test_design(config: Mapping, k: int) -> str:
    """The one design test set k is simulated in: design k mod the number of designs
    (in their configured order); a grid point is simulated in every design."""
    names = list(setting(config, "forces", "designs") or {})
    return names[int(k) % len(names)]


# --------------------------------------------------------------------------
# forces
# --------------------------------------------------------------------------


def designs(config: Mapping, model_id: str) -> dict[str, tuple[float, float]]:
    """Design name -> (lo, hi) for ``model_id``: departures (rule blind) or multiples of p_ref."""
    out = {k: (float(v[0]), float(v[1])) for k, v in (setting(config, "forces", "designs") or {}).items()}
    if setting(config, "forces", "rule") == "blind":
        return out
    per_model = setting(config, "forces", "models") or {}
    chain = [model_id]
    if "+" in model_id:
        sid, did = model_id.split("+")
        chain = [did, sid, model_id]
    for mid in chain:
        for k, v in (per_model.get(mid) or {}).items():
            out[k] = (float(v[0]), float(v[1]))
    return out


def force_factors(config: Mapping, lo: float, hi: float) -> np.ndarray:
    """The ``forces.levels`` values from lo to hi (ascending; ``forces.spacing``)."""
    n = int(setting(config, "forces", "levels"))
    if setting(config, "forces", "spacing") == "linear":
        return np.linspace(lo, hi, n)
    return np.geomspace(lo, hi, n)


def reference_force(
    config: Mapping, model_id: str, params: Mapping[str, float] | None = None, strict: bool = True
) -> float:
    """p_ref [N]: HB phase-resonance force at the model's u_ref (``params``: None = defaults).

    ``strict``: raise ConfigError if there is no phase resonance at u_ref, else return NaN.
    """
    from ..physics import hb

    model = mdl.get_model(model_id, params, scaling(config))
    pr = hb.phase_resonance(model, np.array([model.u_ref]), with_bias=sweep_settings(config).hb_bias)
    p = float(np.asarray(pr["p_amp"])[0])
    if not (math.isfinite(p) and p > 0) and not strict:
        return math.nan
    if not (math.isfinite(p) and p > 0):
        raise ConfigError(
            f"model {model_id!r}: no phase resonance at u_ref = {model.u_ref:g} m "
            f"(p_ref = {p!r}); choose grid values where the model has a resonance"
        )
    return p


#: per-point window figures of a blind design (grid table and rows ``window_*``)
WINDOW_KEYS = ("draw", "departure_target", "span_target", "departure", "span")


@dataclass
class ForceDesign:
    """One force design of a batch: p_ref (n_points,) [N], p_amp and factors =
    p_amp / p_ref (n_points, n_levels) [N], [-]; window: WINDOW_KEYS -> (n_points,)
    (rule blind; NaN under rule reference)."""

    name: str
    lo: float
    hi: float
    factors: np.ndarray
    p_ref: np.ndarray
    p_amp: np.ndarray
    window: dict = field(default_factory=dict)


def blind_windows(config: Mapping, model_id: str, points: Sequence[GridPoint], p_ref: np.ndarray) -> dict:
    """Design name -> {``p_amp`` (n_points, n_levels) [N], WINDOW_KEYS -> (n_points,)}
    of rule blind (:mod:`obsstudy.study.windows`)."""
    from . import windows

    span_range = tuple(float(x) for x in setting(config, "forces", "span"))
    seed = int(setting(config, "forces", "seed"))
    test_seed = int(setting(config, "test_set", "seed"))
    n_draws = int(setting(config, "forces", "draws"))
    n_levels = int(setting(config, "forces", "levels"))
    n_grid = sum(p.split != "test" for p in points)
    bias = sweep_settings(config).hb_bias
    sc = scaling(config)
    curves = [windows.strength(mdl.get_model(model_id, p.params, sc), with_bias=bias) for p in points]
    out = {}
    for name, rng_d in designs(config, model_id).items():
        rows = {k: [] for k in ("p_amp", *WINDOW_KEYS)}
        for p, st, pr in zip(points, curves, p_ref):
            if p.split == "test":  # test set k: its own stream, draw k, one design
                k_draw = p.index - n_grid
                gen = windows.rng(test_seed, name, k_draw)
                if test_design(config, k_draw) != name:
                    rows["p_amp"].append([math.nan] * n_levels)
                    for k in WINDOW_KEYS:
                        rows[k].append(math.nan)
                    continue
            else:
                k_draw = p.index % n_draws  # paired: the same draws for every model
                gen = windows.rng(seed, name, k_draw)
            d_t, span = windows.draw(gen, rng_d, span_range)
            w = windows.window(st, d_t, span, float(pr))
            rows["p_amp"].append(force_factors(config, w.p_lo, w.p_hi).tolist())
            for k, v in zip(WINDOW_KEYS, (k_draw, d_t, span, w.departure, w.span)):
                rows[k].append(float(v))
        out[name] = rows
    return out


@dataclass
class Batch:
    """The work of one simulation job: one model, one method, one chunk of its grid.

    sweep: the swept-sine settings (``SweepSettings`` fields but ``threads``);
    config: the model's part of the study configuration (:func:`model_config`);
    strength: per point its :func:`strength_rank`.
    """

    model_id: str
    method: str
    chunk: int
    points: list[GridPoint]
    designs: list[ForceDesign] = field(default_factory=list)
    sweep: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    strength: list[int] = field(default_factory=list)

    @property
    def param_sets(self) -> list[dict]:
        return [dict(p.params) for p in self.points]

    def sweep_settings(self, threads: int | None = None):
        """``SweepSettings`` of the batch (threads: engine threads of the job)."""
        return sweep_settings({"sweep": self.sweep}, threads)


# --------------------------------------------------------------------------
# jobs
# --------------------------------------------------------------------------


def chunk_size(config: Mapping, method: str) -> int:
    """Parameter sets per simulation job of ``method`` (``config.chunk_size``)."""
    cs = setting(config, "chunk_size")
    if isinstance(cs, Mapping):
        # a method without its own entry: the default's (hb_paper: like hb)
        cs = cs.get(method) or setting({}, "chunk_size", method)
    return int(cs)


def n_chunks(config: Mapping, model_id: str, method: str) -> int:
    """Number of simulation jobs of ``model_id`` and ``method``."""
    spec = grid_spec(config, model_id)
    n = math.prod(len(v[1]) for v in spec.values()) if spec else 1
    n += int(setting(config, "test_set", "sets"))
    return max(1, math.ceil(n / chunk_size(config, method)))


def jobs(config: Mapping) -> list[tuple[str, str, int]]:
    """(model id, method, chunk) of every simulation job, in a stable order."""
    return [
        (mid, meth, c)
        for mid in model_ids(config)
        for meth in methods(config)
        for c in range(n_chunks(config, mid, meth))
    ]


#: digits of the chunk number in the partition file names
CHUNK_DIGITS = 3


def linearity_path(model_id: str, method: str, chunk: int, root: str = "results/linearity") -> str:
    """Partition file of one simulation job (hive layout ``model=ID``)."""
    return f"{root}/model={model_id}/{method}-chunk{chunk:0{CHUNK_DIGITS}d}.parquet"


def model_config(config: Mapping, model_id: str) -> dict:
    """The part of the study configuration that determines ``model_id``'s simulations.

    A valid study configuration by itself (models = [model_id], its grid and
    force designs resolved): the grid functions give the same grid points,
    designs and chunks on it as on ``config``. It leaves out ``methods`` (a
    job has one) and covers both methods' chunk sizes. The workflow passes it
    to the grid job as ``params``, so that a change elsewhere in the
    configuration does not rerun the model's simulations.
    """
    spec = grid_spec(config, model_id)
    return {
        "models": [model_id],
        "scaling": dict(setting(config, "scaling") or {}),
        "grid": {
            "combinations": "none",
            "default": {},
            "combination_default": {},
            "models": {model_id: {p: {k: list(v)} for p, (k, v) in spec.items()}},
        },
        "forces": {
            "levels": int(setting(config, "forces", "levels")),
            "spacing": setting(config, "forces", "spacing"),
            "rule": setting(config, "forces", "rule"),
            "span": [float(x) for x in setting(config, "forces", "span")],
            "seed": int(setting(config, "forces", "seed")),
            "draws": int(setting(config, "forces", "draws")),
            "reference": setting(config, "forces", "reference"),
            "designs": {k: list(v) for k, v in designs(config, model_id).items()},
            "models": {},
        },
        "test_set": {k: int(setting(config, "test_set", k)) for k in ("sets", "seed")},
        "sweep": dict(setting(config, "sweep") or {}),
        "chunk_size": {m: chunk_size(config, m) for m in METHODS},
    }


def table(config: Mapping, model_id: str) -> dict:
    """The model's grid table (``results/grid/ID.json``): all its simulation jobs need.

    ``model``; ``config``: :func:`model_config`; ``sweep``: the swept-sine
    settings as used (every ``SweepSettings`` field but ``threads``, which the
    job sets); ``points``: per grid point ``grid_point``, ``param_id``,
    ``coords``, ``params`` (the varied parameters [SI]), ``p_ref`` [N];
    ``designs``: per design name ``lo``, ``hi``, ``factors`` (multiples of
    p_ref, ascending) and ``p_amp`` [N] (per grid point, the forces
    p_ref * factors); ``chunks``: jobs per method. A job simulates the
    designs in the table's order (the file's: sorted by name). The
    reference forces are HB solutions (:func:`reference_force`), computed here
    once per model (``forces.reference: default``) or per point (``own``).
    """
    mc = model_config(config, model_id)
    points = study_points(mc, model_id)
    n_grid = sum(p.split != "test" for p in points)
    blind = mc["forces"]["rule"] == "blind"
    if mc["forces"]["reference"] == "default" and not blind:
        p_ref = np.full(len(points), reference_force(mc, model_id))
    else:
        # rule blind: p_ref only scales force_factor (NaN where u_ref has no resonance)
        p_ref = np.array([reference_force(mc, model_id, p.params, strict=not blind) for p in points])
    sweep = dataclasses.asdict(sweep_settings(mc))
    del sweep["threads"]
    out_designs = {}
    windows = blind_windows(mc, model_id, points, p_ref) if blind else {}
    for name, (lo, hi) in designs(mc, model_id).items():
        if blind:
            p_amp = np.array(windows[name]["p_amp"])
            extra = {k: windows[name][k] for k in WINDOW_KEYS}
        else:
            p_amp = p_ref[:, None] * force_factors(mc, lo, hi)[None, :]
            for i, p in enumerate(points[n_grid:], start=n_grid):
                if test_design(mc, p.index - n_grid) != name:
                    p_amp[i] = math.nan
            extra = {}
        out_designs[name] = {
            "lo": lo,
            "hi": hi,
            "factors": (p_amp / p_ref[:, None]).tolist(),
            "p_amp": p_amp.tolist(),
            **extra,
        }
    return {
        "model": model_id,
        "config": mc,
        "sweep": sweep,
        "points": [
            {
                "grid_point": p.index,
                "split": p.split,
                "strength": strength_rank(mc, model_id, p),
                "param_id": p.param_id,
                "coords": p.coords,
                "params": p.params,
                "p_ref": float(p_ref[i]),
            }
            for i, p in enumerate(points)
        ],
        "designs": out_designs,
        "chunks": {m: n_chunks(mc, model_id, m) for m in METHODS},
    }


def batch(grid_table: Mapping, method: str, chunk: int) -> Batch:
    """The work of one simulation job, from the model's grid table (:func:`table`).

    Takes the chunk's grid points, forces and sweep settings from the table as
    they are (nothing is recomputed).
    """
    if method not in METHODS:
        raise ConfigError(f"method {method!r}: allowed: {', '.join(METHODS)}")
    model_id = grid_table["model"]
    n = int(grid_table["chunks"][method])
    if not 0 <= chunk < n:
        raise ConfigError(f"model {model_id!r}, method {method!r}: chunk {chunk} out of range 0..{n - 1}")
    cs = chunk_size(grid_table["config"], method)
    rows = slice(chunk * cs, (chunk + 1) * cs)
    sel = grid_table["points"][rows]
    points = [
        GridPoint(
            p["grid_point"], dict(p["coords"]), dict(p["params"]), p["param_id"], p.get("split", "train")
        )
        for p in sel
    ]
    p_ref = np.array([p["p_ref"] for p in sel], dtype=float)
    out = Batch(
        model_id,
        method,
        chunk,
        points,
        sweep=dict(grid_table["sweep"]),
        config=grid_table["config"],
        strength=[int(p.get("strength", -1)) for p in sel],
    )
    for name, d in grid_table["designs"].items():
        out.designs.append(
            ForceDesign(
                name,
                float(d["lo"]),
                float(d["hi"]),
                np.asarray(d["factors"], dtype=float)[rows],
                p_ref,
                np.asarray(d["p_amp"], dtype=float)[rows],
                {
                    k: np.asarray(d.get(k, [math.nan] * len(grid_table["points"])), dtype=float)[rows]
                    for k in WINDOW_KEYS
                },
            )
        )
    return out


# --------------------------------------------------------------------------
# validation (what the JSON schema cannot express)
# --------------------------------------------------------------------------


def _all_param_names(config: Mapping, ids: Sequence[str]) -> list[str]:
    names: dict[str, None] = {}
    for mid in ids:
        for p in _definition(config, mid).params:
            names[p.name] = None
    return list(names)


def validate_study(config: Mapping) -> None:
    """Check model ids, grid parameters and values, force designs and settings.

    Run after the JSON-schema validation (types, ranges, required keys).
    Raises :class:`ConfigError` naming the config key, the bad value and the
    allowed values; returns None if the study is valid.
    """
    m = setting(config, "models")
    if m != "all":
        if isinstance(m, str) or not isinstance(m, Sequence) or not m:
            raise ConfigError(
                f"config key models: expected 'all' or a non-empty list of model ids, got {m!r}"
            )
        for i, mid in enumerate(m):
            check_model_id(f"models[{i}]", mid)
    ids = model_ids(config)

    try:
        scaling(config)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"config key scaling: {e}") from None

    inherit = setting(config, "grid", "combinations")
    if inherit not in INHERIT:
        raise ConfigError(f"config key grid.combinations: {inherit!r}; allowed: {', '.join(INHERIT)}")
    known = _all_param_names(config, mdl.ALL_IDS)
    known_comb = _all_param_names(config, mdl.COMBINATION_IDS)
    for key, allowed_names in (("default", known), ("combination_default", known_comb)):
        for p, v in (setting(config, "grid", key) or {}).items():
            if p not in allowed_names:
                raise ConfigError(
                    f"config key grid.{key}: unknown parameter {p!r}"
                    f"{_suggest(p, allowed_names)}; allowed: {', '.join(allowed_names)}"
                )
            _entry(f"grid.{key}.{p}", v)
    for mid, entry in (setting(config, "grid", "models") or {}).items():
        check_model_id(f"grid.models.{mid}", mid)
        allowed = [p.name for p in _definition(config, mid).params]
        if not isinstance(entry, Mapping) or not entry:
            raise ConfigError(
                f"config key grid.models.{mid}: expected a non-empty mapping "
                f"parameter -> grid values, got {entry!r}; parameters: {', '.join(allowed)}"
            )
        for p, v in entry.items():
            if p not in allowed:
                raise ConfigError(
                    f"config key grid.models.{mid}: unknown parameter {p!r}"
                    f"{_suggest(p, allowed)}; allowed: {', '.join(allowed)}"
                )
            _entry(f"grid.models.{mid}.{p}", v)

    defaults_cache: dict[str, dict] = {}
    for mid in ids:
        src = grid_sources(config, mid)
        base = defaults_cache.setdefault(mid, default_params(config, mid))
        for p, (key, v) in src.items():
            kind, _ = _entry(key, v)
            if kind == "scale" and base[p] == 0:
                raise ConfigError(
                    f"config key {key}: scale factors of parameter {p!r} of model "
                    f"{mid!r} have no effect (its default is 0); use {{values: [...]}}"
                )
        try:
            pts = grid_points(config, mid)
        except mdl.ModelError as e:
            keys = ", ".join(k for k, _ in src.values()) or "grid"
            raise ConfigError(f"config key {keys}: a grid point of model {mid!r} is invalid: {e}") from None
        seen: dict[str, int] = {}
        for pt in pts:
            if pt.param_id in seen:
                raise ConfigError(
                    f"grid of model {mid!r}: points {seen[pt.param_id]} and {pt.index} "
                    f"give the same parameter set {pt.params}"
                )
            seen[pt.param_id] = pt.index

    names = list(setting(config, "forces", "designs") or {})
    if not names:
        raise ConfigError("config key forces.designs: at least one force design NAME: [lo, hi] is needed")

    blind = setting(config, "forces", "rule") == "blind"
    what = "HB departures (forces.rule blind)" if blind else "multiples of p_ref"

    def _range(key, v, what=what):
        if (
            isinstance(v, (str, bytes))
            or not isinstance(v, Sequence)
            or len(v) != 2
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)
        ):
            raise ConfigError(f"config key {key}: expected [lo, hi] {what}, got {v!r}")
        lo, hi = float(v[0]), float(v[1])
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ConfigError(f"config key {key}: need 0 < lo < hi ({what}), got {list(v)!r}")

    for k, v in (setting(config, "forces", "designs") or {}).items():
        _range(f"forces.designs.{k}", v)
    if blind:
        span = setting(config, "forces", "span")
        if not (len(span) == 2 and 0 < float(span[0]) <= float(span[1])):
            raise ConfigError(
                f"config key forces.span: need 0 < lo <= hi (decades of force), got {list(span)!r}"
            )
        per = setting(config, "forces", "models") or {}
        if per:
            raise ConfigError(
                f"config key forces.models: per-model force designs ({', '.join(per)}) are not allowed "
                "with forces.rule blind (one rule for every model); set forces.rule: reference to use them"
            )
    for mid, entry in (setting(config, "forces", "models") or {}).items():
        check_model_id(f"forces.models.{mid}", mid)
        for k, v in (entry or {}).items():
            if k not in names:
                raise ConfigError(
                    f"config key forces.models.{mid}: unknown force design {k!r}"
                    f"{_suggest(k, names)}; allowed: {', '.join(names)}"
                )
            _range(f"forces.models.{mid}.{k}", v)

    meths = methods(config)
    for mth in meths:
        if mth not in METHODS:
            raise ConfigError(f"config key methods: unknown method {mth!r}; allowed: {', '.join(METHODS)}")

    from ..physics.sweep import SweepError, SweepSettings

    sw = dict(setting(config, "sweep") or {})
    if "band" in sw and sw["band"] is not None:
        sw["band"] = tuple(sw["band"])
    try:
        SweepSettings(**sw)
    except TypeError as e:
        fields = ", ".join(SweepSettings.__dataclass_fields__)
        raise ConfigError(f"config key sweep: {e}; allowed: {fields}") from None
    except SweepError as e:
        raise ConfigError(f"config key sweep: {e}") from None

    ref_noise = setting(config, "verdict", "noise")
    noises = [float(x) for x in setting(config, "features", "noise") or []]
    if isinstance(ref_noise, (int, float)) and not isinstance(ref_noise, bool):
        if not any(math.isclose(float(ref_noise), x, rel_tol=1e-12, abs_tol=1e-15) for x in noises):
            raise ConfigError(
                f"config key verdict.noise: {ref_noise!r} is not one of features.noise "
                f"{noises}; allowed: one of those, null (the lowest) or 'all'"
            )
    levels = int(setting(config, "forces", "levels"))
    for n in setting(config, "features", "n_levels") or []:
        if n > levels:
            raise ConfigError(f"config key features.n_levels: {n} levels exceed forces.levels = {levels}")


def sweep_settings(config: Mapping, threads: int | None = None):
    """``SweepSettings`` from ``config.sweep`` (threads: engine threads of the job)."""
    from ..physics.sweep import SweepSettings

    sw = dict(setting(config, "sweep") or {})
    if sw.get("band") is not None:
        sw["band"] = tuple(sw["band"])
    if threads is not None:
        sw["threads"] = int(threads)
    return SweepSettings(**sw)
