"""``smcspo scenario show`` and ``smcspo scenario new``, and the ``--set`` option every
command that loads a scenario takes."""

from __future__ import annotations

import argparse
import os
import re
import sys
import tomllib
from pathlib import Path

from smcspo.errors import ScenarioError

SET_HELP = ("override a scenario field (repeat it for several): the key dotted as in the "
            "file, the value in TOML, so a string is quoted, e.g. "
            "--set impedance.damping=150 --set 'slave.model=\"hydraulic\"' "
            "--set 'sensors.noise_std_deg=[0, 0.01, 0.01]' --set master.inertia.1=1.6 "
            "(a per-joint field's index: 0 base, 1 link2, 2 end_effector)")


def add_set_option(parser: argparse.ArgumentParser) -> None:
    """The repeatable ``--set KEY=VALUE`` option (read by :func:`parse_sets`)."""
    parser.add_argument("--set", action="append", metavar="KEY=VALUE", help=SET_HELP)


OVERRIDES_HELP = ("a TOML file of overrides, dotted keys as in --set (e.g. the best.toml "
                  "'smcspo tune' writes: \"controller.K\" = [8.0, 250.0, 25.0]); tables are "
                  "read key by key; --set wins over it")


def add_overrides_option(parser: argparse.ArgumentParser) -> None:
    """The ``--overrides FILE`` option (read by :func:`cli_overrides`)."""
    parser.add_argument("--overrides", metavar="FILE", help=OVERRIDES_HELP)


def _flatten(table: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def load_overrides(path: str | Path) -> dict[str, object]:
    """An override file: TOML whose keys are dotted scenario keys (quoted, ``"controller.K"
    = 250``) or tables of them (``[controller]`` ``K = 250``), flattened to dotted keys.
    Every key is checked against the scenario schema, the refusal naming the file."""
    import copy

    from smcspo.config.loader import apply_overrides
    from smcspo.config.presets import preset

    p = Path(path)
    if not p.is_file():
        raise ScenarioError(str(p), "", "no such override file" + (" (it is a folder)" if p.is_dir() else ""))
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(p), "", f"cannot read the file: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(p), "", f"invalid TOML: {exc}") from None
    out = _flatten(data)
    raw = preset("paper")
    for k in out:
        try:
            apply_overrides(copy.deepcopy(raw), {k: 0.0})
        except ScenarioError as exc:
            # an index into a list the preset does not have (obstacles) is the scenario's to judge
            if "entr" in exc.message and "index" in exc.message or "nothing to override" in exc.message:
                continue
            raise ScenarioError(str(p), k, exc.message) from None
    return out


def cli_overrides(args: argparse.Namespace) -> dict[str, object]:
    """A command's overrides: ``--overrides FILE``, then each ``--set`` (which wins)."""
    out = load_overrides(args.overrides) if getattr(args, "overrides", None) else {}
    out.update(parse_sets(getattr(args, "set", None)))
    return out


def load_with_overrides(scenario: str, args: argparse.Namespace):
    """``load_scenario(scenario)`` with the command's :func:`cli_overrides`; a value of
    the override file that the scenario refuses is blamed on that file."""
    from smcspo.config import load_scenario

    overrides = cli_overrides(args)
    try:
        return load_scenario(scenario, overrides=overrides)
    except ScenarioError as exc:
        path = getattr(args, "overrides", None)
        if exc.file == "<override>" and path:
            sets = parse_sets(getattr(args, "set", None))
            norm = exc.key.replace("[", ".").replace("]", "")
            owners = [k for k in overrides if norm == k or norm.startswith(k + ".")
                      or k.startswith(norm + ".")]
            if owners and not any(k in sets for k in owners):
                raise ScenarioError(path, exc.key, exc.message.split(" (refused with")[0]) from None
        raise


def parse_sets(items: list[str] | None) -> dict[str, object]:
    """``KEY=VALUE`` pairs with TOML values (``mismatch.slave_inertia=1.5``); a value that
    is not TOML is taken as a string."""
    out: dict[str, object] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError("<--set>", item, "expected KEY=VALUE, e.g. mismatch.slave_inertia=1.5")
        try:
            out[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = value.strip()
    return out


def _show(args: argparse.Namespace) -> int:
    from smcspo import __version__
    from smcspo.config import resolve
    from smcspo.config.dump import dumps_scenario

    sc = load_with_overrides(args.scenario, args)
    sets = (f" --overrides {args.overrides}" if args.overrides else "") + "".join(
        f" --set {s}" for s in args.set or [])
    header = (f"{args.scenario}{sets}, resolved by smcspo {__version__} from\n"
              f"{resolve(args.scenario)}:\n"
              "every field with its value, the preset, the file and the overrides merged;\n"
              "`smcspo simulate` on this file runs to the same log. Left out: fields without\n"
              "a value, and the observer gains that eq. 32 derives from lambda_d or\n"
              "tau_hw_s (`smcspo gains --lambda-d ...` prints them).")
    sys.stdout.write(dumps_scenario(sc, header=header))
    return 0


#: The top-level ``name = ...`` line of a scenario file (before its first table).
_NAME_LINE = re.compile(r"""^name\s*=\s*("(?:[^"\\]|\\.)*"|'[^']*')[ \t]*(#.*)?$""", re.M)


def renamed(text: str, name: str) -> str:
    """A scenario file's text with its top-level ``name`` set to ``name`` (added after
    the leading comments if the file has none); everything else, comments included, as
    it was."""
    first_table = re.search(r"^\s*\[", text, re.M)
    head_end = first_table.start() if first_table else len(text)
    value = _toml_string(name)
    match = _NAME_LINE.search(text, 0, head_end)
    if match:
        return text[:match.start(1)] + value + text[match.end(1):]
    lead = re.match(r"(?:[ \t]*(?:#.*)?\n)*", text)
    at = lead.end() if lead else 0
    return text[:at] + f"name = {value}\n" + text[at:]


def _toml_string(value: str) -> str:
    import tomli_w

    return tomli_w.dumps({"v": value}).removeprefix("v = ").strip()


def _new(args: argparse.Namespace) -> int:
    from smcspo import __version__
    from smcspo.config import loads_scenario, resolve

    dest = Path(args.file)
    if dest.suffix != ".toml":
        raise ScenarioError(str(dest), "", "a scenario file's name ends in .toml")
    if dest.exists() or dest.is_symlink():
        raise ScenarioError(str(dest), "", "already exists; not overwritten (choose another "
                                           "name or remove it first)")
    if not dest.parent.is_dir():
        raise ScenarioError(str(dest), "", f"the folder {dest.parent} does not exist")
    source = resolve(args.source)
    try:
        text = source.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(source), "", f"cannot read the file: {exc}") from None
    header = (f"# Started from {args.source} by `smcspo scenario new` (smcspo {__version__}).\n"
              f"# Run it with `smcspo simulate {dest.name}`; `smcspo scenario show "
              f"{dest.name}` prints\n# every field with its value, the preset's included.\n\n")
    text = header + renamed(text, dest.stem)
    # refused here, not at its first run: a relative replay_csv may not follow the copy
    loads_scenario(text, file=str(dest), base_dir=dest.parent)
    _write_new(dest, text)
    print(f"wrote {dest} (from {source}); edit it, then: smcspo simulate {dest}",
          file=sys.stderr)
    return 0


def _write_new(dest: Path, text: str) -> None:
    """Write ``dest`` whole or not at all, never over an existing file: the text goes to
    a temporary file beside it (with the user's umask), which is then linked in (a link
    fails if the name exists)."""
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.part")
    try:
        with open(tmp, "x", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.link(tmp, dest)
    except FileExistsError:
        raise ScenarioError(str(dest), "", "already exists; not overwritten") from None
    except OSError as exc:
        raise ScenarioError(str(dest), "", f"cannot write the file: {exc.strerror}") from None
    finally:
        tmp.unlink(missing_ok=True)


def add_cli(sub) -> None:
    from smcspo.cli import examples

    p = sub.add_parser(
        "scenario", help="show a scenario resolved, or start a new scenario file",
        description="Show a scenario with every field resolved, or start a new scenario "
                    "file from a built-in one.",
        **examples("smcspo scenario show paper/end-effector-contact > resolved.toml",
                   "smcspo scenario new --from paper/end-effector-contact my-contact.toml"))
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    s = actions.add_parser(
        "show", help="print the resolved scenario as a TOML file",
        description="Print the scenario, preset, file and overrides resolved, as a TOML "
                    "file with every field and its value; `smcspo simulate` on that file "
                    "runs to the same log.",
        **examples("smcspo scenario show paper/end-effector-contact",
                   "smcspo scenario show my.toml --set impedance.damping=150 > resolved.toml"))
    s.add_argument("scenario", help="a scenario .toml file or a built-in name (see 'smcspo scenarios')")
    add_set_option(s)
    add_overrides_option(s)
    s.set_defaults(handler=_show)
    n = actions.add_parser(
        "new", help="write a new scenario file from a built-in one, with its comments",
        description="Copy a built-in scenario (or a scenario file), with the comments that "
                    "explain its values, to FILE under the name FILE's stem. An existing "
                    "FILE is never overwritten.",
        **examples("smcspo scenario new --from paper/end-effector-contact my-contact.toml"))
    n.add_argument("file", metavar="FILE", help="the new scenario file (.toml)")
    n.add_argument("--from", dest="source", default="paper/end-effector-contact",
                   metavar="NAME|FILE",
                   help="the scenario to start from (default paper/end-effector-contact)")
    n.set_defaults(handler=_new)
