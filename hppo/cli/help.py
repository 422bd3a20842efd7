"""``hppo <command> --help``: what the command does, its groups and its settings, fast.

Hydra's own ``--help`` composes the whole config (about a second, plus Hydra's
import) and prints a generic page that lists the internal ``schema_*`` entries.
This page is read from the same two homes the composition reads, without
importing Hydra, OmegaConf or anything the command runs:

- the config groups and their options: the ``.yaml`` files of ``hppo.conf`` (the
  ``schema_*`` entries are left out), the command's default for each group from
  its primary config's ``defaults`` list;
- the command's own settings: the fields of its schema dataclass
  (:data:`hppo.config.commands.COMMAND_SCHEMAS`, read with :mod:`ast`), each
  with its default and its ``#:`` comment, and the value the command's ``.yaml``
  sets instead (with that line's comment).

``group=option`` and ``key=value`` on the command line are shown as chosen.
Hydra's page stays one flag away (``--hydra-help``; ``--cfg job`` prints the
composed config).  ``tests/cli/test_help.py`` checks every value shown against
Hydra's composition.
"""

from __future__ import annotations

import ast
import re
import shutil
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: what each command does, and one command line that shows it
ABOUT: dict[str, tuple[str, str]] = {
    "train": (
        "Train PPO alone (controller=ppo) or inside the hybrid (controller=hybrid: PPO "
        "swings up, the balancer takes over near upright); the run folder keeps the "
        "best evaluated model in best/.",
        "hppo train plant=acrobot",
    ),
    "evaluate": (
        "Evaluate a controller over N episodes under one disturbance: episodes.csv, "
        "summary.csv and plots in the run folder.",
        "hppo evaluate plant=cartpole controller=energy disturbance=impulse",
    ),
    "compare": (
        "The paper's Tables 1 and 2, measured: train and evaluate every controller on "
        "both plants over seeds, with confidence intervals (report.md, CSV, figures).",
        "hppo compare seeds=5",
    ),
    "linearize": (
        "The python-control checks behind the gains: linearisations, LQR and SMC "
        "designs, their closed loops and the hand-over region.",
        "hppo linearize plant=acrobot",
    ),
    "robustness": (
        "RealAIGym's robustness protocol (v2) for the acrobot or the pendubot: six categories "
        "x 21 levels, the board's score first, then the RealAI performance score; -m "
        "controller=a,b compares controllers.",
        "hppo robustness controller=energy",
    ),
    "export": (
        "A controller for a robot: policy.onnx, controller.json and a README, run "
        "with hppo.deploy.",
        "hppo export model=outputs/train/<run>/best",
    ),
    "tune": (
        "An Optuna study of the command the hparams_search preset names: each trial runs it "
        "in its own folder with the preset's overrides, then any key=value given here, then "
        "the trial's values; training trials can be pruned at their evaluations. "
        "trials.csv, best.yaml and the study (study.db) in the run folder; resume=<run> "
        "continues the study.",
        "hppo tune hparams_search=smc_gains hparams_search.n_trials=20 plant=acrobot",
    ),
}


def _conf_dir() -> Path:
    """The folder of ``hppo.conf`` (``conf/`` in a checkout, inside the package installed)."""
    import hppo.conf

    return Path(hppo.conf.__path__[0])


@dataclass
class Setting:
    """One top-level key of a command: its default, where it comes from and what it is."""

    key: str
    value: str
    doc: str


def _config_source() -> Path:
    import hppo.config

    return Path(hppo.config.__path__[0]) / "commands.py"


def _field_docs(lines: list[str], node: ast.AnnAssign) -> str:
    """The ``#:`` comment of a dataclass field: on the lines before it, or after it."""
    line = lines[node.lineno - 1]
    after = line.split("#:", 1)[1].strip() if "#:" in line else ""
    before: list[str] = []
    i = node.lineno - 2
    while i >= 0 and lines[i].strip().startswith("#:"):
        before.insert(0, lines[i].strip()[2:].strip())
        i -= 1
    return " ".join([*before, after]).strip()


def _default_text(value: ast.expr | None, names: dict[str, Any]) -> str:
    """A field's default as YAML would show it.

    ``MISSING``: ``???``; factories: their value; ``names``: the module's constants,
    :func:`_constants`.
    """
    if value is None:
        return "???"
    if isinstance(value, ast.Call) and getattr(value.func, "id", "") == "field":
        for kw in value.keywords:
            if kw.arg == "default_factory":
                f = kw.value
                if isinstance(f, ast.Lambda):
                    return _literal(f.body, names)
                return f"{ast.unparse(f)}()"  # a nested config: its own keys
        return "???"
    if isinstance(value, ast.Name) and value.id == "MISSING":
        return "???"
    return _literal(value, names)


def _literal(node: ast.expr, names: dict[str, Any]) -> str:
    try:
        return _yaml_text(_value(node, names))
    except ValueError:
        return ast.unparse(node)


def _value(node: ast.expr, names: dict[str, Any]) -> Any:
    """A literal, a constant's name or ``list(<constant>)``, evaluated (else ValueError)."""
    if isinstance(node, ast.Name) and node.id in names:
        return names[node.id]
    if (isinstance(node, ast.Call) and getattr(node.func, "id", "") in ("list", "tuple")
            and len(node.args) == 1 and not node.keywords):  # fmt: skip
        return list(_value(node.args[0], names))
    return ast.literal_eval(node)


def _module_constants(tree: ast.Module) -> dict[str, Any]:
    """``NAME = <literal>`` at a module's top level."""
    out: dict[str, Any] = {}
    for n in tree.body:
        target: ast.expr
        if isinstance(n, ast.AnnAssign) and n.value is not None:
            target, value = n.target, n.value
        elif isinstance(n, ast.Assign) and len(n.targets) == 1:
            target, value = n.targets[0], n.value
        else:
            continue
        if isinstance(target, ast.Name):
            try:
                out[target.id] = _value(value, out)
            except (ValueError, TypeError, SyntaxError):
                continue
    return out


def _constants(tree: ast.Module, package: Path) -> dict[str, Any]:
    """The constants a schema's defaults may name.

    The module's own and those it imports by name from another hppo module (read from its
    file, not imported).
    """
    out: dict[str, Any] = {}
    for n in tree.body:
        if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("hppo."):
            src = package.joinpath(*str(n.module).split(".")[1:]).with_suffix(".py")
            if not src.is_file():
                continue
            theirs = _module_constants(ast.parse(src.read_text(encoding="utf-8")))
            out.update({a.asname or a.name: theirs[a.name] for a in n.names if a.name in theirs})
    return {**out, **_module_constants(tree)}


def _yaml_text(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml_text(x) for x in v) + "]"
    return str(v)


def schema_settings(command: str) -> list[Setting]:
    """The fields of ``command``'s schema: key, default (``???``: none) and ``#:`` doc."""
    path = _config_source()
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    tree = ast.parse(text)
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    names = _constants(tree, path.parent.parent)
    table: dict[str, str] = {}
    for n in tree.body:
        if not isinstance(n, (ast.AnnAssign, ast.Assign)):
            continue
        target = n.target if isinstance(n, ast.AnnAssign) else n.targets[0]
        if getattr(target, "id", "") == "COMMAND_SCHEMAS" and isinstance(n.value, ast.Dict):
            table = {ast.literal_eval(k): v.id for k, v in zip(n.value.keys, n.value.values)
                     if isinstance(k, ast.expr) and isinstance(v, ast.Name)}  # fmt: skip
    cls = classes[table[command]]
    return [
        Setting(node.target.id, _default_text(node.value, names), _field_docs(lines, node))
        for node in cls.body
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
    ]


_TOP = re.compile(r"^([A-Za-z_][\w]*):\s*(.*?)\s*(?:#\s*(.*))?$")


def command_yaml(command: str) -> tuple[dict[str, str | None], dict[str, tuple[str, str]]]:
    """The command's primary config: its group defaults and its top-level values.

    The values as YAML shows them (nested ones ``{...}``), with their line's comment.
    """
    import yaml

    text = (_conf_dir() / f"{command}.yaml").read_text(encoding="utf-8")
    doc = yaml.safe_load(text) or {}
    defaults: dict[str, str | None] = {}
    for entry in doc.get("defaults", []):
        if isinstance(entry, dict):
            for group, option in entry.items():
                defaults[str(group)] = None if option is None else str(option)
    comments = {m.group(1): (m.group(3) or "").strip()
                for m in map(_TOP.match, text.splitlines()) if m}  # fmt: skip
    values = {k: ("{...}" if isinstance(v, dict) else _yaml_text(v), comments.get(k, ""))
              for k, v in doc.items() if k not in ("defaults", "hydra")}  # fmt: skip
    return defaults, values


def group_options(group: str) -> list[str]:
    """The options of a config group (its ``.yaml`` files, ``schema_*`` left out)."""
    folder = _conf_dir() / group
    if not folder.is_dir():
        return []
    return sorted(p.stem for p in folder.glob("*.yaml") if not p.stem.startswith("schema_"))


def _overrides(args: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for a in args:
        if a.startswith("-") or "=" not in a:
            continue
        key, _, value = a.lstrip("+~").partition("=")
        out[key] = value
    return out


def _width() -> int:
    """The page's width: the terminal's, at most 100 columns."""
    return min(shutil.get_terminal_size((100, 24)).columns, 100)


def _rows(rows: list[tuple[str, str]], width: int, gap: int = 2) -> list[str]:
    """Two columns: ``left`` padded, ``right`` wrapped under itself."""
    col = min(max((len(k) for k, _ in rows), default=0) + gap, 34)
    out = []
    for left, right in rows:
        wrapped = textwrap.wrap(right, max(width - col - 2, 20), break_on_hyphens=False) or [""]
        if len(left) + gap > col:
            out.append(f"  {left}")
            out.extend(f"  {' ' * col}{w}" for w in wrapped if w)
        else:
            out.append(f"  {left.ljust(col)}{wrapped[0]}".rstrip())
            out.extend(f"  {' ' * col}{w}" for w in wrapped[1:])
    return out


def shown_groups(
    command: str, given: dict[str, str] | None = None
) -> list[tuple[str, list[str], str | None]]:
    """``(group, options, chosen)`` for each config group of ``command``.

    ``chosen``: on the command line, else the command's default; None: no option by default.
    """
    given = given or {}
    defaults, _ = command_yaml(command)
    out = []
    for group, default in defaults.items():
        options = group_options(group)
        if options:
            out.append((group, options, given.get(group, default)))
    return out


def shown_settings(command: str, given: dict[str, str] | None = None) -> list[Setting]:
    """The command's own settings as the page shows them: each value and its doc.

    The value is the one the command's ``.yaml`` sets (or the schema's default; nested
    configs ``{...}``).
    """
    given = given or {}
    defaults, values = command_yaml(command)
    out = []
    for s in schema_settings(command):
        if s.key in defaults:  # a config group: listed with the groups
            continue
        value, comment = values.get(s.key, (s.value, ""))
        doc = s.doc if comment in s.doc else f"{s.doc}; {comment}" if s.doc else comment
        if value == "{...}" or value.endswith("()"):  # a nested config: its keys are key.subkey=...
            value, doc = "{...}", f"{doc} (keys: {s.key}.<key>=...)".strip()
        if s.key in given:
            value, doc = given[s.key], f"(given; default {value}) {doc}".strip()
        out.append(Setting(s.key, value, doc))
    return out


def command_help(command: str, args: list[str] | None = None, width: int | None = None) -> str:
    """The page ``hppo <command> --help`` prints (``args``: the rest of its command line)."""
    width = width or _width()
    given = _overrides(args or [])
    about, example = ABOUT[command]
    out = [f"usage: hppo {command} [group=option ...] [key=value ...] [-m] [--cfg job]", ""]
    out += textwrap.wrap(about, width, break_on_hyphens=False)
    out += [f"example: {example}", ""]
    group_rows = []
    for group, options, chosen in shown_groups(command, given):
        tag = "(chosen)" if group in given else "(default)"
        names = [f"{o} {tag}" if o == chosen else o for o in options]
        group_rows.append((group, ", ".join(names) + (" (none by default)" if chosen is None
                                                      else "")))  # fmt: skip
    if group_rows:
        out.append("config groups (group=option; each option has its own keys, "
                   "e.g. plant.preset=...):")  # fmt: skip
        out += _rows(group_rows, width)
        out.append("")
    out.append(f"settings (key=value; defaults of hppo {command}):")
    out += _rows([(f"{s.key}={s.value}", s.doc) for s in shown_settings(command, given)], width)
    out += [
        "",
        *textwrap.wrap(
            f"`hppo {command} --cfg job` prints the whole config as composed (add "
            f"`--package plant` for one group); `-m` with key=a,b runs one job per value "
            f"(a Hydra sweep); Hydra's own help: `hppo {command} --hydra-help`.",
            width,
            break_on_hyphens=False,
        ),
    ]
    return "\n".join(out) + "\n"


def groups_overview(width: int | None = None) -> str:
    """The config groups of every command and their options (``hppo --help``)."""
    width = width or _width()
    folders = sorted(p for p in _conf_dir().iterdir() if p.is_dir() and group_options(p.name))
    rows = [(p.name, ", ".join(group_options(p.name))) for p in folders]
    return "\nconfig groups (group=option):\n" + "\n".join(_rows(rows, width)) + "\n"
