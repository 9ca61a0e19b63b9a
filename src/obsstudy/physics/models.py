"""Model catalogue: one definition per model id (paper Table 1 parameters).

A model is a mass ``m`` [kg] and a tuple of force elements
(``elements.py``): the equation of motion is

    m u'' + sum(rate elements)(u') + sum(static elements)(u) + z = p(t)

with ``z`` the force of the (at most one) hysteretic state element.
Harmonic balance, the time engine, ``obsstudy models`` and the docs all read
this module, so adding a model is one entry in ``_SINGLE``.

Ids: the 16 single models of the spec, and ``STIFFNESS+DAMPING`` for each of
the 11 nonlinear stiffness models with each of the 4 damping models (44
combinations). A combination takes the stiffness model's host (m, c and its
restoring force) and adds the damping model's element. Hysteretic elements
(elasto_slip, valanis) live at another scale in the paper, so in a
combination they are scaled to the host (see ``HysteresisScaling``).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from . import elements as el


class ModelError(InputError):
    """A model id or parameter is invalid; the message names it and the allowed values."""


# --------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------

#: symbol -> (unit, meaning); the single source of parameter documentation
PARAM_DOCS: dict[str, tuple[str, str]] = {
    "m": ("kg", "mass"),
    "c": ("N s/m", "viscous damping coefficient"),
    "k": ("N/m", "linear stiffness"),
    "k0": ("N/m", "stiffness of the spring parallel to the hysteretic element"),
    "k1": ("N/m", "stiffness below the first threshold (Jenkins: stick stiffness)"),
    "k1_es": ("N/m", "stick stiffness of the elasto-slip element in a combination"),
    "k2": ("N/m", "stiffness beyond the first threshold"),
    "k3": ("N/m", "stiffness beyond the second threshold"),
    "b": ("m", "first threshold (clearance, kink position)"),
    "g": ("m", "second threshold (upper stop of the off-centre clearance)"),
    "knl": ("N/m^3", "cubic stiffness coefficient"),
    "alpha": ("N", "arctan force scale"),
    "beta": ("1/m", "arctan displacement scale"),
    "cnl": ("N s^2/m^2", "quadratic damping coefficient"),
    "Fc": ("N", "Coulomb friction force mu Nf"),
    "mu": ("-", "friction coefficient of the slider"),
    "Nf": ("N", "normal force on the slider"),
    "s": (
        "-",
        "Jenkins smoothing exponent; 0 = exact return map (default), the paper's time integration used 10",
    ),
    "E0": ("N/m", "Valanis initial (stick) stiffness"),
    "Et": ("N/m", "Valanis tangent stiffness on the slip line"),
    "sigma0": ("N", "Valanis yield force"),
    "kappa": ("-", "Valanis hardening/shape parameter, 0 < kappa < 1"),
}


@dataclass(frozen=True)
class Param:
    """A model parameter: default value and allowed open/closed interval."""

    name: str
    default: float
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False

    @property
    def unit(self) -> str:
        return PARAM_DOCS[self.name][0]

    @property
    def doc(self) -> str:
        return PARAM_DOCS[self.name][1]

    def allowed(self) -> str:
        lo = "(" if self.lo_open else "["
        hi = ")" if self.hi_open else "]"
        a = "-inf" if self.lo == -math.inf else f"{self.lo:g}"
        b = "inf" if self.hi == math.inf else f"{self.hi:g}"
        hi = ")" if self.hi == math.inf else hi
        return f"{lo}{a}, {b}{hi}"

    def contains(self, x: float) -> bool:
        if not math.isfinite(x):
            return False
        if x < self.lo or (self.lo_open and x == self.lo):
            return False
        if x > self.hi or (self.hi_open and x == self.hi):
            return False
        return True


def _pos(name, default):
    return Param(name, default, lo=0.0, lo_open=True)


def _nonneg(name, default):
    return Param(name, default, lo=0.0)


def _neg(name, default):
    return Param(name, default, hi=0.0, hi_open=True)


def _any(name, default):
    return Param(name, default)


HOST = (_pos("m", 1.5), _nonneg("c", 0.8))


# --------------------------------------------------------------------------
# model definitions
# --------------------------------------------------------------------------

Elements = tuple[tuple[int, float, float, float, float], ...]


def _e(kind: int, *p: float):
    q = list(p) + [0.0] * (4 - len(p))
    return (kind, float(q[0]), float(q[1]), float(q[2]), float(q[3]))


@dataclass(frozen=True)
class ModelDef:
    """Definition of one single model of the catalogue.

    ``restoring(P)``: elements of f_s (static and hysteretic);
    ``damping(P)``: rate elements of f_d apart from viscous c;
    ``checks``: cross-parameter conditions ``(predicate(P), message)``;
    ``k_ref``/``u_ref``: reference stiffness [N/m] and characteristic
    amplitude [m] of a stiffness model, used to scale hysteretic elements
    into it in combinations (and as a scale for sweep design);
    ``extra``: for damping models, the parameters that a combination adds.
    """

    id: str
    family: str  # 'linear' | 'stiffness' | 'damping'
    f_s: str
    f_d: str
    params: tuple[Param, ...]
    restoring: Callable[[Mapping[str, float]], list]
    damping: Callable[[Mapping[str, float]], list] = lambda P: []
    checks: tuple[tuple[Callable[[Mapping[str, float]], bool], str], ...] = ()
    k_ref: Callable[[Mapping[str, float]], float] | None = None
    u_ref: Callable[[Mapping[str, float]], float] | None = None
    extra: tuple[str, ...] = ()
    term: str = ""
    symmetric: bool = True
    note: str = ""


def _stops_sym(dk, b):
    return [_e(el.STOP_UP, dk, b), _e(el.STOP_DOWN, dk, -b)]


_SINGLE: tuple[ModelDef, ...] = (
    ModelDef(
        "linear",
        "linear",
        "k u",
        "c u'",
        HOST + (_pos("k", 6e3),),
        lambda P: [_e(el.SPRING, P["k"])],
        k_ref=lambda P: P["k"],
        u_ref=lambda P: 0.01,
    ),
    ModelDef(
        "piecewise_linear",
        "stiffness",
        "k1 u for |u|<b; k2 u + (k1-k2) b sgn(u) outside",
        "c u'",
        HOST + (_pos("k1", 5e3), _nonneg("k2", 7e3), _pos("b", 0.04)),
        lambda P: [_e(el.SPRING, P["k1"])] + _stops_sym(P["k2"] - P["k1"], P["b"]),
        k_ref=lambda P: P["k1"],
        u_ref=lambda P: P["b"],
    ),
    ModelDef(
        "preloaded_piecewise_linear",
        "stiffness",
        "k1 u for u<b; k2 u + (k1-k2) b for b<u<g; k3 u + (k1-k2) b + (k2-k3) g for u>g",
        "c u'",
        HOST + (_pos("k1", 9e3), _nonneg("k2", 5e3), _nonneg("k3", 9e3), _pos("b", 0.05), _pos("g", 0.10)),
        lambda P: [
            _e(el.SPRING, P["k1"]),
            _e(el.STOP_UP, P["k2"] - P["k1"], P["b"]),
            _e(el.STOP_UP, P["k3"] - P["k2"], P["g"]),
        ],
        checks=((lambda P: P["b"] < P["g"], "needs b < g"),),
        k_ref=lambda P: P["k1"],
        u_ref=lambda P: P["b"],
        symmetric=False,
    ),
    ModelDef(
        "bilinear",
        "stiffness",
        "k1 u for u<0; k2 u for u>0",
        "c u'",
        HOST + (_pos("k1", 9e3), _pos("k2", 6e3)),
        lambda P: [_e(el.SPRING, P["k1"]), _e(el.STOP_UP, P["k2"] - P["k1"], 0.0)],
        k_ref=lambda P: 0.5 * (P["k1"] + P["k2"]),
        u_ref=lambda P: 0.05,
        symmetric=False,
        note="no length scale of its own: combinations use u_ref = 0.05 m, the offset of bilinear_offset",
    ),
    ModelDef(
        "bilinear_offset",
        "stiffness",
        "k1 u for u<b; k2 u + (k1-k2) b for u>b",
        "c u'",
        HOST + (_pos("k1", 9e3), _pos("k2", 12e3), _pos("b", 0.05)),
        lambda P: [_e(el.SPRING, P["k1"]), _e(el.STOP_UP, P["k2"] - P["k1"], P["b"])],
        k_ref=lambda P: P["k1"],
        u_ref=lambda P: P["b"],
        symmetric=False,
    ),
    ModelDef(
        "clearance",
        "stiffness",
        "0 for |u|<b; k2 (u - b sgn(u)) outside",
        "c u'",
        HOST + (_pos("k2", 6e3), _pos("b", 0.2)),
        lambda P: _stops_sym(P["k2"], P["b"]),
        # at A = b the stops are just touched (keq = 0): use 2b, where they act
        k_ref=lambda P: P["k2"],
        u_ref=lambda P: 2 * P["b"],
    ),
    ModelDef(
        "offcenter_clearance",
        "stiffness",
        "0 for -b<u<g; k2 (u-g) for u>g; k2 (u+b) for u<-b",
        "c u'",
        HOST + (_pos("k2", 6e3), _pos("g", 0.2), _pos("b", 0.4)),
        lambda P: [_e(el.STOP_UP, P["k2"], P["g"]), _e(el.STOP_DOWN, P["k2"], -P["b"])],
        k_ref=lambda P: P["k2"],
        u_ref=lambda P: 2 * min(P["g"], P["b"]),
        symmetric=False,
    ),
    ModelDef(
        "saturation",
        "stiffness",
        "k1 u for |u|<b; k1 b sgn(u) + k2 (u - b sgn(u)) outside",
        "c u'",
        HOST + (_pos("k1", 5e3), _nonneg("k2", 0.0), _pos("b", 0.04)),
        lambda P: [_e(el.SPRING, P["k1"])] + _stops_sym(P["k2"] - P["k1"], P["b"]),
        checks=((lambda P: P["k2"] < P["k1"], "needs k2 < k1 (saturation softens)"),),
        k_ref=lambda P: P["k1"],
        u_ref=lambda P: P["b"],
        note="continuous form of the paper's k1 b + k2 u (identical for k2 = 0)",
    ),
    ModelDef(
        "cubic_softening",
        "stiffness",
        "k u + knl u^3 (knl < 0)",
        "c u'",
        HOST + (_pos("k", 6e3), _neg("knl", -4e6)),
        lambda P: [_e(el.SPRING, P["k"]), _e(el.CUBIC, P["knl"])],
        k_ref=lambda P: P["k"],
        u_ref=lambda P: math.sqrt(P["k"] / abs(P["knl"])),
    ),
    ModelDef(
        "cubic_hardening",
        "stiffness",
        "k u + knl u^3 (knl > 0)",
        "c u'",
        HOST + (_pos("k", 6e3), _pos("knl", 7e6)),
        lambda P: [_e(el.SPRING, P["k"]), _e(el.CUBIC, P["knl"])],
        k_ref=lambda P: P["k"],
        u_ref=lambda P: math.sqrt(P["k"] / abs(P["knl"])),
    ),
    ModelDef(
        "arctan_pos",
        "stiffness",
        "k u + alpha atan(beta u) (alpha > 0: softening)",
        "c u'",
        HOST + (_pos("k", 6e3), _pos("alpha", 1.0), _pos("beta", 40.0)),
        lambda P: [_e(el.SPRING, P["k"]), _e(el.ARCTAN, P["alpha"], P["beta"])],
        k_ref=lambda P: P["k"],
        u_ref=lambda P: 1.0 / P["beta"],
    ),
    ModelDef(
        "arctan_neg",
        "stiffness",
        "k u + alpha atan(beta u) (alpha < 0: stiffening)",
        "c u'",
        HOST + (_pos("k", 6e3), _neg("alpha", -1.0), _pos("beta", 40.0)),
        lambda P: [_e(el.SPRING, P["k"]), _e(el.ARCTAN, P["alpha"], P["beta"])],
        checks=(
            (
                lambda P: P["k"] + P["alpha"] * P["beta"] > 0,
                "needs k + alpha beta > 0 (positive small-amplitude stiffness)",
            ),
        ),
        k_ref=lambda P: P["k"],
        u_ref=lambda P: 1.0 / P["beta"],
    ),
    ModelDef(
        "quadratic_damping",
        "damping",
        "k u",
        "c u' + cnl u' |u'|",
        HOST + (_pos("k", 6e3), _pos("cnl", 8.0)),
        lambda P: [_e(el.SPRING, P["k"])],
        damping=lambda P: [_e(el.QUADRATIC, P["cnl"])],
        extra=("cnl",),
        term="cnl u' |u'|",
        k_ref=lambda P: P["k"],
        # amplitude at which quadratic damping equals the viscous part at resonance
        u_ref=lambda P: (
            3 * math.pi * P["c"] / (8 * P["cnl"] * math.sqrt(P["k"] / P["m"])) if P["c"] > 0 else 0.01
        ),
    ),
    ModelDef(
        "coulomb_friction",
        "damping",
        "k u",
        "c u' + Fc sgn(u')",
        HOST + (_pos("k", 6e3), _pos("Fc", 0.85)),
        lambda P: [_e(el.SPRING, P["k"])],
        damping=lambda P: [_e(el.COULOMB, P["Fc"])],
        extra=("Fc",),
        term="Fc sgn(u')",
        k_ref=lambda P: P["k"],
        # amplitude below which friction dissipates more than the viscous part
        u_ref=lambda P: 4 * P["Fc"] / (math.pi * math.sqrt(P["k"] / P["m"]) * P["c"]) if P["c"] > 0 else 0.01,
    ),
    ModelDef(
        "elasto_slip",
        "damping",
        "k0 u + R (Jenkins: k1 in series with slider mu Nf)",
        "c u'",
        (
            _pos("m", 1.0),
            _nonneg("c", 1.0),
            _nonneg("k0", 100.0),
            _pos("k1", 80.0),
            _pos("mu", 0.3),
            _pos("Nf", 40.0),
            _nonneg("s", 0.0),
        ),
        lambda P: [_e(el.SPRING, P["k0"]), _e(el.JENKINS, P["k1"], P["mu"] * P["Nf"], P["s"])],
        extra=("k1", "mu", "Nf", "s"),
        term="R (Jenkins element)",
        k_ref=lambda P: P["k0"] + P["k1"],
        u_ref=lambda P: P["mu"] * P["Nf"] / P["k1"],
        note="exact return map by default (s = 0); s > 0 selects the smoothed element",
    ),
    ModelDef(
        "valanis",
        "damping",
        "k0 u + F_V (Valanis eq. 30-31)",
        "c u'",
        HOST
        + (
            _nonneg("k0", 6e5),
            _pos("E0", 2.2e6),
            _nonneg("Et", 1.4e5),
            _pos("sigma0", 180.0),
            Param("kappa", 0.7, lo=0.0, hi=1.0, lo_open=True, hi_open=True),
        ),
        lambda P: [_e(el.SPRING, P["k0"]), _e(el.VALANIS, P["E0"], P["Et"], P["sigma0"], P["kappa"])],
        checks=((lambda P: P["Et"] < P["E0"], "needs Et < E0"),),
        extra=("E0", "Et", "sigma0", "kappa"),
        term="F_V (Valanis element)",
        k_ref=lambda P: P["k0"] + P["E0"],
        u_ref=lambda P: P["sigma0"] / P["E0"],
    ),
)

SINGLE: dict[str, ModelDef] = {d.id: d for d in _SINGLE}
STIFFNESS_IDS = tuple(d.id for d in _SINGLE if d.family == "stiffness")
DAMPING_IDS = tuple(d.id for d in _SINGLE if d.family == "damping")
COMBINATION_IDS = tuple(f"{s}+{d}" for s in STIFFNESS_IDS for d in DAMPING_IDS)
ALL_IDS = tuple(SINGLE) + COMBINATION_IDS

#: stiffness family of a model without a stiffness nonlinearity
LINEAR_STIFFNESS = "linear"
#: damping family of a model without a damping nonlinearity (viscous c only)
LINEAR_DAMPING = "viscous"
#: the stiffness and damping family vocabularies, in catalogue order
STIFFNESS_FAMILIES = (LINEAR_STIFFNESS,) + STIFFNESS_IDS
DAMPING_FAMILIES = (LINEAR_DAMPING,) + DAMPING_IDS


# --------------------------------------------------------------------------
# combinations
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class HysteresisScaling:
    """How a hysteretic element is put into a stiffness host (configuration).

    The host has a reference stiffness k_ref [N/m] and a characteristic
    amplitude u_ref [m] (``ModelDef.k_ref``/``u_ref``: e.g. k1 and b for
    piecewise_linear, k and sqrt(k/|knl|) for cubic stiffness). The element
    keeps the stiffness ratios of its own model and gets a slip displacement
    proportional to u_ref:

    * elasto_slip: k1_es = ``jenkins_stiffness_ratio`` * k_ref (paper:
      k1/k0 = 0.8); slip force mu Nf = k1_es * ``slip_ratio`` * u_ref, with
      mu = 0.3 kept and Nf derived.
    * valanis: E0 = ``valanis_E0_ratio`` * k_ref, Et = ``valanis_Et_ratio`` *
      k_ref (paper: E0/k0 = 2.2e6/6e5, Et/k0 = 1.4e5/6e5); sigma0 = E0 *
      ``slip_ratio`` * u_ref; kappa as in the paper.
    """

    jenkins_stiffness_ratio: float = 0.8
    valanis_E0_ratio: float = 2.2e6 / 6e5
    valanis_Et_ratio: float = 1.4e5 / 6e5
    slip_ratio: float = 0.5

    def defaults(self, damping: ModelDef, host: Mapping[str, float], sdef: ModelDef) -> dict:
        d = {p.name: p.default for p in damping.params}
        kr = sdef.k_ref(host)
        ur = sdef.u_ref(host)
        if damping.id == "elasto_slip":
            k1 = self.jenkins_stiffness_ratio * kr
            fs = k1 * self.slip_ratio * ur
            return {"k1_es": k1, "mu": d["mu"], "Nf": fs / d["mu"], "s": d["s"]}
        if damping.id == "valanis":
            e0 = self.valanis_E0_ratio * kr
            return {
                "E0": e0,
                "Et": self.valanis_Et_ratio * kr,
                "sigma0": e0 * self.slip_ratio * ur,
                "kappa": d["kappa"],
            }
        return {name: d[name] for name in damping.extra}


DEFAULT_SCALING = HysteresisScaling()

# combination parameter name -> name in the damping model's own definition
_RENAME = {"elasto_slip": {"k1_es": "k1"}}


def _combination_def(sid: str, did: str, scaling: HysteresisScaling) -> ModelDef:
    sdef, ddef = SINGLE[sid], SINGLE[did]
    host = {p.name: p.default for p in sdef.params}
    dflt = scaling.defaults(ddef, host, sdef)
    rename = _RENAME.get(did, {})
    back = {v: k for k, v in rename.items()}
    extra = []
    for name in ddef.extra:
        p = next(q for q in ddef.params if q.name == name)
        new = back.get(name, name)
        extra.append(Param(new, dflt[new], p.lo, p.hi, p.lo_open, p.hi_open))

    def as_damping(P):
        Q = {p.name: p.default for p in ddef.params}
        for p in extra:
            Q[rename.get(p.name, p.name)] = P[p.name]
        return Q

    def restoring(P):
        # a damping model's restoring list starts with its host spring (k or
        # k0): the stiffness model replaces it
        own = ddef.restoring(as_damping(P))[1:]
        return sdef.restoring(P) + own

    checks = sdef.checks + tuple((lambda P, f=f: f(as_damping(P)), msg) for f, msg in ddef.checks)
    hysteretic = did in ("elasto_slip", "valanis")
    return ModelDef(
        f"{sid}+{did}",
        "combination",
        f"{sdef.f_s} + {ddef.term}" if hysteretic else sdef.f_s,
        sdef.f_d if hysteretic else f"{sdef.f_d} + {ddef.term}",
        sdef.params + tuple(extra),
        restoring,
        damping=lambda P: ddef.damping(as_damping(P)),
        checks=checks,
        k_ref=sdef.k_ref,
        u_ref=sdef.u_ref,
        symmetric=sdef.symmetric and ddef.symmetric,
    )


def definition(model_id: str, scaling: HysteresisScaling = DEFAULT_SCALING) -> ModelDef:
    """The ``ModelDef`` of any id (single or ``STIFFNESS+DAMPING``)."""
    if model_id in SINGLE:
        return SINGLE[model_id]
    if "+" in model_id:
        sid, _, did = model_id.partition("+")
        if sid in STIFFNESS_IDS and did in DAMPING_IDS:
            return _combination_def(sid, did, scaling)
    raise ModelError(
        f"unknown model id {model_id!r}; allowed: {', '.join(SINGLE)} "
        f"or STIFFNESS+DAMPING with STIFFNESS in {{{', '.join(STIFFNESS_IDS)}}} "
        f"and DAMPING in {{{', '.join(DAMPING_IDS)}}}"
    )


def families(model_id: str) -> tuple[str, str]:
    """(stiffness family, damping family) of a model id.

    A stiffness model is its own stiffness family with damping
    ``LINEAR_DAMPING``, a damping model ``LINEAR_STIFFNESS`` with its own
    damping family, a combination ``STIFFNESS+DAMPING`` both parts, the
    linear model ``(LINEAR_STIFFNESS, LINEAR_DAMPING)``. Raises
    ``ModelError`` for an unknown id.
    """
    d = definition(model_id)
    if d.family == "combination":
        s, _, dd = model_id.partition("+")
        return s, dd
    if d.family == "stiffness":
        return model_id, LINEAR_DAMPING
    if d.family == "damping":
        return LINEAR_STIFFNESS, model_id
    return LINEAR_STIFFNESS, LINEAR_DAMPING


# --------------------------------------------------------------------------
# resolved models
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Model:
    """A validated model: id, parameter values and its packed elements.

    ``kinds``: int64[n_el] element codes; ``pars``: float64[n_el, 4].
    """

    id: str
    params: dict
    m: float
    kinds: np.ndarray = field(repr=False)
    pars: np.ndarray = field(repr=False)
    symmetric: bool = True

    @property
    def stiffness(self) -> str:
        """Stiffness family (``families``)."""
        return families(self.id)[0]

    @property
    def damping(self) -> str:
        """Damping family (``families``)."""
        return families(self.id)[1]

    @property
    def param_id(self) -> str:
        return param_id(self.id, self.params)

    @property
    def params_json(self) -> str:
        return json.dumps(self.params, sort_keys=True)

    @property
    def c(self) -> float:
        return float(self.params["c"])

    @property
    def u_ref(self) -> float:
        """Characteristic amplitude [m] where the model's nonlinearity acts
        (stiffness host's for combinations); sets force ranges and scales."""
        return float(definition(self.id).u_ref(self.params))

    @property
    def k_ref(self) -> float:
        """Reference stiffness [N/m] of the model (host's for combinations)."""
        return float(definition(self.id).k_ref(self.params))

    def has(self, kind: int) -> bool:
        return bool(np.any(self.kinds == kind))

    @property
    def has_state(self) -> bool:
        return self.has(el.JENKINS) or self.has(el.VALANIS)

    def f_s(self, u):
        """Static restoring force [N] at displacement(s) u [m] (no hysteretic element)."""
        u = np.atleast_1d(np.asarray(u, dtype=float))
        return el.static_force_array(self.kinds, self.pars, u)

    def f_d(self, v):
        """Damping force [N] at velocity(ies) v [m/s] (Coulomb as Fc sgn v)."""
        v = np.atleast_1d(np.asarray(v, dtype=float))
        return el.rate_force_array(self.kinds, self.pars, v)

    def k_small(self) -> float:
        """Tangent stiffness [N/m] at u = 0 of all elastic and stuck elements."""
        k = 0.0
        for kind, p in zip(self.kinds, self.pars):
            if kind in el.STATIC_KINDS:
                k += el.static_tangent(int(kind), p[0], p[1], 0.0)
            elif kind == el.JENKINS:
                k += p[0]
            elif kind == el.VALANIS:
                k += p[0]
        return k


def param_id(model_id: str, params: Mapping[str, float]) -> str:
    """Stable 12-hex-digit hash of the model id and its sorted parameters."""
    blob = json.dumps({"model": model_id, "params": {k: float(v) for k, v in params.items()}}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def defaults(model_id: str) -> dict:
    return {p.name: p.default for p in definition(model_id).params}


def get_model(
    model_id: str, params: Mapping[str, float] | None = None, scaling: HysteresisScaling = DEFAULT_SCALING
) -> Model:
    """Validate ``params`` (overrides of the defaults) and build the model.

    Raises ``ModelError`` naming the model, the parameter and the allowed
    values for an unknown id or name, a non-numeric, non-finite or
    out-of-range value, or a violated cross-parameter condition.
    """
    d = definition(model_id, scaling)
    spec = {p.name: p for p in d.params}
    P = {p.name: p.default for p in d.params}
    for name, value in (params or {}).items():
        if name not in spec:
            raise ModelError(f"model {model_id!r}: unknown parameter {name!r}; allowed: {', '.join(spec)}")
        if isinstance(value, bool):
            raise ModelError(f"model {model_id!r}: parameter {name!r} must be a number, got {value!r}")
        try:
            x = float(value)
        except (TypeError, ValueError, OverflowError):
            raise ModelError(
                f"model {model_id!r}: parameter {name!r} must be a number, got {value!r}"
            ) from None
        P[name] = x
    for name, p in spec.items():
        if P[name] is None:
            raise ModelError(f"model {model_id!r}: parameter {name!r} has no value")
        if not p.contains(P[name]):
            raise ModelError(
                f"model {model_id!r}: parameter {name!r} = {P[name]!r} "
                f"[{p.unit}] is outside the allowed range {p.allowed()}"
            )
    for ok, msg in d.checks:
        if not ok(P):
            vals = ", ".join(f"{k}={v:g}" for k, v in P.items())
            raise ModelError(f"model {model_id!r}: {msg} (got {vals})")
    # viscous element always present (also for c = 0), so that every
    # parameter set of a model has the same element structure (one batch)
    elems = d.restoring(P) + d.damping(P) + [_e(el.VISCOUS, P["c"])]
    kinds = np.array([e[0] for e in elems], dtype=np.int64)
    pars = np.array([e[1:] for e in elems], dtype=np.float64).reshape(-1, 4)
    return Model(model_id, dict(sorted(P.items())), P["m"], kinds, pars, d.symmetric)


def catalogue() -> list[dict]:
    """One record per id: family, formulas, parameters with defaults and units."""
    out = []
    for mid in ALL_IDS:
        d = definition(mid)
        m = get_model(mid)
        elems = []
        for kind, p in zip(m.kinds, m.pars):
            name, names = el.KIND_NAMES[int(kind)], el.KINDS[el.KIND_NAMES[int(kind)]][1]
            elems.append(f"{name}(" + ", ".join(f"{a}={v:.6g}" for a, v in zip(names, p)) + ")")
        out.append(
            {
                "id": mid,
                "family": d.family,
                "f_s": d.f_s,
                "f_d": d.f_d,
                "elements": elems,
                "params": [
                    {
                        "name": p.name,
                        "default": p.default,
                        "unit": p.unit,
                        "allowed": p.allowed(),
                        "doc": p.doc,
                    }
                    for p in d.params
                ],
                "note": d.note,
            }
        )
    return out
