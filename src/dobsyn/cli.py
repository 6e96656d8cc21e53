"""Command line: a thin layer over the public API.

Exit status: 0 success, 2 bad input (one line naming the field), 3 infeasible
specification or a design whose certificates fail, 1 internal error.
Nothing is written unless the command succeeds.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .config import load_config
from .design import design
from .errors import DobsynError, InfeasibleError, InputError
from .examples import example_names, example_path
from .files import write_json_atomic

__all__ = ["main"]


def _config_path(args) -> Path:
    if args.example is not None:
        try:
            return example_path(args.example)
        except KeyError:
            raise InputError("--example", f"unknown example '{args.example}' "
                             f"(available: {', '.join(example_names())})") from None
    if args.config is None:
        raise InputError("CONFIG", "give a configuration file or --example NAME")
    return Path(args.config)


def _cmd_design(args) -> int:
    spec = load_config(_config_path(args))
    d = design(spec)
    print(d.summary())
    failures = d.failures()
    if failures:
        raise InfeasibleError("design does not pass its certificates: " + "; ".join(failures))
    out = write_json_atomic(Path(args.out) / "design.json", d.to_dict())
    print(f"wrote {out}")
    return 0


def _cmd_examples(args) -> int:
    for name in example_names():
        print(f"{name:12s} {example_path(name)}")
    return 0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dobsyn", description=(
        "H-infinity optimal disturbance observers for stable plants with RHP zeros and dead time."))
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("design", help="design and certify a Q filter; writes DIR/design.json")
    d.add_argument("config", nargs="?", help="TOML configuration file")
    d.add_argument("--example", help="use a shipped example instead (see 'dobsyn examples')")
    d.add_argument("--out", default="out", help="output folder (default: out)")
    d.set_defaults(func=_cmd_design)
    e = sub.add_parser("examples", help="list the shipped example configurations")
    e.set_defaults(func=_cmd_examples)
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except DobsynError as e:
        print(f"dobsyn: {e}", file=sys.stderr)
        return e.exit_status
    except KeyboardInterrupt:
        print("dobsyn: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a bug, not bad input: one line unless asked for the traceback
        if os.environ.get("DOBSYN_DEBUG"):
            raise
        print(f"dobsyn: internal error: {type(e).__name__}: {e} (set DOBSYN_DEBUG=1 for a "
              "traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
