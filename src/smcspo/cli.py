"""The ``smcspo`` command: a thin layer over the Python API.

Each sub-command lives in the module that owns its idea and registers itself through an
``add_cli(subparsers)`` function; this module only collects them and turns
:class:`smcspo.errors.SmcspoError` into a message and an exit status (no traceback).
"""

from __future__ import annotations

import argparse
import signal
import sys

from smcspo.errors import SmcspoError


class _Formatter(argparse.HelpFormatter):
    """argparse's formatter, but an epilog of examples keeps its lines as written."""

    def _fill_text(self, text, width, indent):
        if text.startswith("example"):
            return "\n".join(indent + line for line in text.splitlines())
        return super()._fill_text(text, width, indent)


def examples(*commands: str) -> dict:
    """``add_parser`` keywords for a command's help that ends with example commands."""
    head = "example:" if len(commands) == 1 else "examples:"
    return {"epilog": "\n  ".join((head, *commands)), "formatter_class": _Formatter}


#: Examples of the commands whose modules (gains/, sweep/) do not give their own yet.
_EXAMPLES = {
    "gains": ("smcspo gains --lambda-d 13 --eps0 1          # design by pole placement (eq. 31-33)",
              "smcspo gains --k1 39 --k2 507 --alpha3 10 --eps0 1 --c 13 --K 250 --plant 59.52 5241.66",
              "smcspo gains --table3 --json                # the check of the paper's Table 3"),
    "sweep": ("smcspo sweep robustness-smcspo-vs-pid        # a built-in sweep (see smcspo sweeps)",
              "smcspo sweep my-sweep.toml --out sweeps/mine --workers 2",
              "smcspo sweep my-sweep.toml --format svg --no-titles   # vector figures",
              "smcspo sweep robustness-smcspo-vs-pid --overrides tune/smcspo-identified/best.toml"),
    "sweeps": ("smcspo sweeps",),
    "delay-margin": ("smcspo delay-margin paper/link2-contact --joint link2",
                     "smcspo delay-margin paper/link2-contact --joint link2 "
                     "--set channel.loss=0.1 --set 'channel.passivity=\"tdpa\"'"),
    "stability": ("smcspo stability paper/link2-contact --joint link2",
                  "smcspo stability my-contact.toml --json --set impedance.force_scale=0.01"),
}
_DESCRIPTIONS = {
    "sweeps": "List the built-in sweeps: name, number of runs and what each varies. Run one "
              "with 'smcspo sweep NAME'.",
}


def build_parser() -> argparse.ArgumentParser:
    from smcspo import __version__, commission, gains, identify
    from smcspo.analysis import delay, stability
    from smcspo.config import cli as config_cli
    from smcspo.experiments import compare, reproduce
    from smcspo.runtime import devices as runtime_devices, processes as runtime_processes
    from smcspo.logs import export
    from smcspo.sim import cli as sim_cli
    from smcspo import warmup
    from smcspo.sweep import cli as sweep_cli
    from smcspo.tune import cli as tune_cli
    from smcspo.view import cli as view_cli

    parser = argparse.ArgumentParser(
        prog="smcspo",
        description="SMCSPO bilateral teleoperation of a 3-DOF hydraulic manipulator. "
                    "'smcspo COMMAND --help' describes each command.",
        **examples("smcspo scenarios",
                   "smcspo simulate paper/end-effector-contact --set duration_s=10",
                   "smcspo scenario new --from paper/end-effector-contact my-contact.toml",
                   "smcspo reproduce --out results/"),
    )
    parser.add_argument("--version", action="version", version=f"smcspo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sim_cli.add_cli(sub)
    config_cli.add_cli(sub)
    gains.add_cli(sub)
    identify.add_cli(sub)
    commission.add_cli(sub)
    reproduce.add_cli(sub)
    compare.add_cli(sub)
    sweep_cli.add_cli(sub)
    tune_cli.add_cli(sub)
    stability.add_cli(sub)
    delay.add_cli(sub)
    runtime_devices.add_cli(sub)
    runtime_processes.add_cli(sub)
    export.add_cli(sub)
    warmup.add_cli(sub)
    view_cli.add_cli(sub)
    for name, lines in _EXAMPLES.items():
        p = sub.choices[name]
        if not p.epilog:
            p.epilog, p.formatter_class = examples(*lines).values()
    for name, text in _DESCRIPTIONS.items():
        sub.choices[name].description = sub.choices[name].description or text
    return parser


def _terminate(signum, frame):  # noqa: ARG001
    raise KeyboardInterrupt


def _unraisable(args) -> None:
    """``sys.unraisablehook``: a KeyboardInterrupt (Ctrl-C, or SIGTERM by
    :func:`_terminate`) that lands in a callback from C, where Python cannot raise it
    (llvmlite's object-cache callback while Numba compiles), would be printed as an
    ignored exception with its traceback, and lost. It is delivered again instead, as a
    SIGINT that the interpreter raises as soon as the callback has returned."""
    if args.exc_type is not None and issubclass(args.exc_type, KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)
        return
    sys.__unraisablehook__(args)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # SIGTERM ends a command as Ctrl-C does: flushed rows kept, partial output removed
    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.unraisablehook = _unraisable
    try:
        return int(args.handler(args) or 0)
    except SmcspoError as exc:
        print(f"smcspo: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("smcspo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
