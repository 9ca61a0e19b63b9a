"""Command line: ``obsstudy models`` and ``obsstudy simulate``.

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
from .models import catalogue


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
        raise argparse.ArgumentTypeError(
            f"--param {name}: value must be a number, got {value!r}") from None


def _positive(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not np.isfinite(x) or x <= 0:
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text!r}")
    return x


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="obsstudy", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"obsstudy {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    m = sub.add_parser("models", help="list every model id with parameters, defaults and units")
    m.add_argument("--json", action="store_true", help="print the catalogue as JSON")

    s = sub.add_parser("simulate", help="linearity-plot rows of one model into a Parquet file")
    s.add_argument("--model", required=True, help="model id (see 'obsstudy models')")
    s.add_argument("--param", action="append", type=_param, default=[], metavar="NAME=VALUE",
                   help="override a parameter (SI units), repeatable")
    s.add_argument("--method", required=True, choices=("hb", "time"))
    s.add_argument("--force", required=True, nargs="+", type=_positive, metavar="P",
                   help="force amplitudes [N]")
    s.add_argument("--sweep", choices=("up", "down", "both"), default="both",
                   help="time method: sweep direction(s) (default both)")
    s.add_argument("--band", nargs=2, type=_positive, metavar=("F_LO", "F_HI"),
                   help="time method: sweep band [Hz] instead of the automatic one")
    s.add_argument("--duration", type=_positive, metavar="SECONDS",
                   help="time method: sweep duration [s] instead of the automatic one")
    s.add_argument("--threads", type=int, default=None, help="engine threads (default: all cores)")
    s.add_argument("--out", required=True, metavar="FILE.parquet", help="output Parquet file")
    return p


def _cmd_models(args) -> int:
    cat = catalogue()
    if args.json:
        print(json.dumps(cat, indent=1))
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
    from .simulate import simulate_batch
    from .sweep import SweepSettings

    if args.method == "hb" and (args.band or args.duration):
        raise InputError("--band and --duration apply to --method time only")
    if args.band and args.band[0] >= args.band[1]:
        raise InputError(f"--band: F_LO must be below F_HI, got {args.band[0]:g} {args.band[1]:g}")
    if not args.out.endswith(".parquet"):
        raise InputError(f"--out must name a .parquet file, got {args.out!r}")
    params = dict(args.param)
    settings = SweepSettings(band=tuple(args.band) if args.band else None,
                             duration=args.duration, threads=args.threads)
    sweeps = ("up", "down") if args.sweep == "both" else (args.sweep,)
    df = simulate_batch(args.model, [params], np.array(args.force), args.method, sweeps,
                        settings, progress=True)
    write_parquet(df, args.out, provenance(settings=settings.__dict__, model=args.model))
    cols = ["method", "sweep", "level", "branch", "p_amp", "u_amp", "f_res", "zeta_eq",
            "u_mean", "jump", "status"]
    with __import__("pandas").option_context("display.width", 160, "display.max_rows", 200):
        print(df[cols].to_string(index=False, float_format=lambda x: f"{x:.6g}"))
    print(f"wrote {len(df)} rows to {args.out}", file=sys.stderr)
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "models":
            return _cmd_models(args)
        return _cmd_simulate(args)
    except InputError as exc:
        print(f"obsstudy: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
