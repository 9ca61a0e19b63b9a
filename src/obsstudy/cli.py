"""Command line: ``obsstudy models``, ``obsstudy simulate`` and ``obsstudy classify``.

Errors in the input (unknown model or parameter, bad value, bad option)
print one line ``obsstudy: error: ...`` naming what is wrong and exit with
status 2; nothing is written.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from . import __version__
from .errors import InputError
from .physics.models import catalogue


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: same one-line form, exit 2
        self.print_usage(sys.stderr)
        self.exit(2, f"obsstudy: error: {message}\n")


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"--param expects NAME=VALUE, got {text!r}")
    try:
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param {name}: value must be a number, got {value!r}") from None


def _positive(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not np.isfinite(x) or x <= 0:
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text!r}")
    return x


def _setting_value(name: str, text: str, hint: str):
    """``text`` parsed by the type ``hint`` of the sweep setting ``name`` (InputError if bad)."""
    t = text.strip()
    optional = "None" in hint
    if optional and t.lower() in ("none", "null"):
        return None
    base = hint.replace("| None", "").strip()
    try:
        if base == "bool":
            flags = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}
            if t.lower() not in flags:
                raise ValueError
            return flags[t.lower()]
        if base == "int":
            return int(t)
        if base == "float":
            return float(t)
        if base.startswith("tuple"):
            lo, hi = (float(x) for x in t.split(","))
            return (lo, hi)
    except ValueError:
        pass
    want = {
        "bool": "true or false",
        "int": "an integer",
        "float": "a number",
    }.get(base, "two numbers F_LO,F_HI")
    raise InputError(f"--set {name}: expected {want}{' or none' if optional else ''}, got {text!r}")


def sweep_overrides(items) -> dict:
    """``--set NAME=VALUE`` items -> {setting: value} for ``SweepSettings`` (InputError if bad)."""
    import dataclasses

    from .physics.sweep import SweepSettings

    hints = {
        f.name: f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
        for f in dataclasses.fields(SweepSettings)
    }
    allowed = ", ".join(hints)
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError(f"--set expects NAME=VALUE, got {item!r}; names: {allowed}")
        if name not in hints:
            raise InputError(f"--set: unknown sweep setting {name!r}; allowed: {allowed}")
        out[name] = _setting_value(name, value, hints[name])
    return out


def build_parser() -> argparse.ArgumentParser:
    from .io import METHODS

    p = _Parser(prog="obsstudy", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"obsstudy {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    m = sub.add_parser("models", help="list every model id with parameters, defaults and units")
    fmt = m.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help="print the catalogue as JSON")
    fmt.add_argument(
        "--markdown", action="store_true", help="print the catalogue as the Markdown of docs/models.md"
    )

    s = sub.add_parser("simulate", help="linearity-plot rows of one model into a Parquet file")
    s.add_argument("--model", required=True, help="model id (see 'obsstudy models')")
    s.add_argument(
        "--param",
        action="append",
        type=_param,
        default=[],
        metavar="NAME=VALUE",
        help="override a parameter (SI units), repeatable",
    )
    s.add_argument("--method", required=True, choices=METHODS)
    s.add_argument(
        "--force", required=True, nargs="+", type=_positive, metavar="P", help="force amplitudes [N]"
    )
    s.add_argument(
        "--sweep",
        choices=("up", "down", "both"),
        default="both",
        help="time method: sweep direction(s) (default both)",
    )
    s.add_argument(
        "--band",
        nargs=2,
        type=_positive,
        metavar=("F_LO", "F_HI"),
        help="time method: sweep band [Hz] instead of the automatic one",
    )
    s.add_argument(
        "--duration",
        type=_positive,
        metavar="SECONDS",
        help="time method: sweep duration [s] instead of the automatic one",
    )
    s.add_argument("--threads", type=int, default=None, help="engine threads (default: all cores)")
    s.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        dest="settings",
        help="sweep setting (obsstudy.physics.sweep.SweepSettings), repeatable, e.g. "
        "points_per_cycle=96 or lag=0.01; band=F_LO,F_HI; none for optional ones",
    )
    s.add_argument("--out", required=True, metavar="FILE.parquet", help="output Parquet file")

    c = sub.add_parser("classify", help="classify a measured linearity plot (CSV, docs/measured.md)")
    c.add_argument(
        "measured",
        metavar="MEASURED.csv",
        help="columns p_amp [N], u_amp [m], f_res [Hz], optional sweep (up|down); optional "
        "measurements, each group complete: u_mean [m] (offset); h2, h3 [-] with h2_phase, h3_phase "
        "[rad] (harmonics); fs_u [m], fs_v [m/s], fs_r [N] (force-state snapshot: space-separated "
        "lists, needed at the lowest and the largest force of each sweep). The columns present choose "
        "the classifier: plot only, one measurement, or all (docs/measured.md)",
    )
    c.add_argument(
        "--model-dir",
        default="results/model",
        metavar="DIR",
        help="trained plot classifier (default results/model, written by the study); a plot with "
        "measurement columns uses the technique's classifier beside it, "
        "DIR/../techniques/TECHNIQUE/model (results/techniques/TECHNIQUE/model)",
    )
    c.add_argument("--top", type=int, default=5, metavar="N", help="model ids in the ranking (default 5)")
    c.add_argument(
        "--method",
        choices=("auto", *METHODS),
        default="auto",
        help="classifier: time (swept sine), hb (phase resonance), hb_paper (phase resonance "
        "by the paper's HB); auto (default): time if the plot has up and down sweeps, else hb",
    )
    c.add_argument("--json", action="store_true", help="print the result as one JSON object")
    return p


def catalogue_markdown() -> str:
    """docs/models.md, generated from the model definitions."""
    lines = [
        "# Model catalogue",
        "",
        "Generated by `obsstudy models --markdown` from `src/obsstudy/physics/models.py`; "
        "do not edit by hand. SI units. Physics: docs/physics.md.",
        "",
    ]
    for rec in catalogue():
        lines += [
            f"## `{rec['id']}` ({rec['family']})",
            "",
            f"f_s = {rec['f_s']}; f_d = {rec['f_d']}",
            "",
            "elements at the defaults: " + ", ".join(f"`{e}`" for e in rec["elements"]),
            "",
        ]
        if rec["note"]:
            lines += [f"Note: {rec['note']}", ""]
        lines += ["| parameter | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
        lines += [
            f"| {q['name']} | {q['default']:.6g} | {q['unit']} | {q['allowed']} | {q['doc']} |"
            for q in rec["params"]
        ]
        lines.append("")
    return "\n".join(lines)


def _cmd_models(args) -> int:
    cat = catalogue()
    if args.json:
        print(json.dumps(cat, indent=1))
        return 0
    if args.markdown:
        print(catalogue_markdown(), end="")
        return 0
    for rec in cat:
        print(f"{rec['id']}  [{rec['family']}]")
        print(f"    f_s = {rec['f_s']};  f_d = {rec['f_d']}")
        for q in rec["params"]:
            print(f"    {q['name']:<7} = {q['default']:<12.6g} {q['unit']:<10} {q['allowed']:<14} {q['doc']}")
        if rec["note"]:
            print(f"    note: {rec['note']}")
    return 0


def _cmd_simulate(args) -> int:
    from .io import provenance, write_parquet
    from .physics.simulate import simulate_batch
    from .physics.sweep import SweepSettings

    if args.method != "time" and (args.band or args.duration):
        raise InputError("--band and --duration apply to --method time only")
    if args.band and args.band[0] >= args.band[1]:
        raise InputError(f"--band: F_LO must be below F_HI, got {args.band[0]:g} {args.band[1]:g}")
    if not args.out.endswith(".parquet"):
        raise InputError(f"--out must name a .parquet file, got {args.out!r}")
    params = dict(args.param)
    kw = {"band": tuple(args.band) if args.band else None, "duration": args.duration, "threads": args.threads}
    over = sweep_overrides(args.settings)
    for name in over.keys() & {k for k, v in kw.items() if v is not None}:
        raise InputError(f"--set {name} and --{name} given: use one")
    settings = SweepSettings(**(kw | over))
    sweeps = ("up", "down") if args.sweep == "both" else (args.sweep,)
    df = simulate_batch(
        args.model, [params], np.array(args.force), args.method, sweeps, settings, progress=True
    )
    write_parquet(
        df, args.out, provenance(command=args.command_line, settings=settings.__dict__, model=args.model)
    )
    cols = [
        "method",
        "sweep",
        "level",
        "branch",
        "p_amp",
        "u_amp",
        "f_res",
        "zeta_eq",
        "u_mean",
        "jump",
        "status",
    ]
    with __import__("pandas").option_context("display.width", 160, "display.max_rows", 200):
        print(df[cols].to_string(index=False, float_format=lambda x: f"{x:.6g}"))
    print(f"wrote {len(df)} rows to {args.out}", file=sys.stderr)
    return 0


def _cmd_classify(args) -> int:
    from .learn.measured import classify_measured, format_result

    res = classify_measured(args.measured, args.model_dir, args.top, args.method)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"measured plot: {args.measured}")
        print(format_result(res))
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    args.command_line = " ".join(["obsstudy", *argv])
    try:
        if args.command == "models":
            return _cmd_models(args)
        if args.command == "classify":
            return _cmd_classify(args)
        return _cmd_simulate(args)
    except InputError as exc:
        print(f"obsstudy: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
