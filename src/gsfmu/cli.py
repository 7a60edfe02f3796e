"""The ``gsfmu`` command line.  Bad arguments exit with status 2 and a message naming them."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .conventions import INPUT_NAMES
from .trim import TABLE_I_POINTS, Trim, TrimError, trim_helix


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def _format_trim(tr: Trim) -> str:
    e = tr.eta
    lines = [f"Trim of the helix V = {e.speed:g} m/s, yaw rate = {math.degrees(e.yaw_rate):g} deg/s, "
             f"gamma = {math.degrees(e.gamma):g} deg   (scaled residual {tr.residual:.1e})"]
    names = ("u", "v", "w")
    lines += [f"  {n:<8}{x:12.5f}  m/s" for n, x in zip(names, tr.v)]
    lines += [f"  {n:<8}{math.degrees(x):12.5f}  deg/s" for n, x in zip(("p", "q", "r"), tr.omega)]
    lines += [f"  {'phi':<8}{math.degrees(tr.phi):12.5f}  deg",
              f"  {'theta':<8}{math.degrees(tr.theta):12.5f}  deg",
              f"  {'alpha':<8}{math.degrees(tr.alpha):12.5f}  deg",
              f"  {'beta':<8}{math.degrees(tr.beta):12.5f}  deg"]
    for name, x in zip(INPUT_NAMES, tr.inputs):
        lines.append(f"  {name:<8}{x:12.3f}  rpm" if name == "n" else
                     f"  {name:<8}{math.degrees(x):12.5f}  deg")
    return "\n".join(lines)


def _cmd_trim(args, parser) -> int:
    if args.table_i:
        points = TABLE_I_POINTS
    else:
        missing = [f"--{n}" for n in ("speed", "yaw-rate", "gamma")
                   if getattr(args, n.replace("-", "_")) is None]
        if missing:
            parser.error(f"the following arguments are required: {', '.join(missing)} (or --table-i)")
        if args.speed <= 0:
            parser.error(f"argument --speed: must be > 0 m/s, got {args.speed:g}")
        if abs(args.gamma) >= 90:
            parser.error(f"argument --gamma: must satisfy |gamma| < 90 deg, got {args.gamma:g}")
        points = ((args.speed, args.yaw_rate, args.gamma),)
    trims = []
    for V, yr, g in points:
        try:
            trims.append(trim_helix(V, math.radians(yr), math.radians(g)))
        except TrimError as exc:
            print(f"gsfmu trim: error: {exc}", file=sys.stderr)
            return 1
    data = [t.to_dict() for t in trims]
    payload = data[0] if len(data) == 1 and not args.table_i else data
    if args.output:
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        Path(args.output).write_text(json.dumps(payload, indent=2) + "\n")
    if args.json:
        print(json.dumps(payload, indent=2))
    else:
        print("\n\n".join(_format_trim(t) for t in trims))
        if args.output:
            print(f"\nwrote {args.output}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gsfmu", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("trim", help="trim the vehicle on a helix eta = [V, yaw rate, gamma]",
                       description="Trim on a helix with roll = 0 and bow planes = 0 (paper section 3.2). "
                                   "Paper units: m/s, deg/s, deg; gamma > 0 climbs.")
    p.add_argument("--speed", type=_finite_float, help="total speed V, m/s (> 0)")
    p.add_argument("--yaw-rate", type=_finite_float, help="yaw rate, deg/s")
    p.add_argument("--gamma", type=_finite_float, help="flight-path angle, deg (|gamma| < 90, > 0 climbs)")
    p.add_argument("--table-i", action="store_true",
                   help="trim the six design points of the paper (V = 2 m/s; yaw rate -4.6, 0, 4.6 deg/s; "
                        "gamma 0, 19.5 deg)")
    p.add_argument("--json", action="store_true", help="print SI values as JSON")
    p.add_argument("-o", "--output", help="also write the JSON to this file")
    p.set_defaults(func=_cmd_trim, parser=p)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return args.func(args, args.parser)


if __name__ == "__main__":
    sys.exit(main())
