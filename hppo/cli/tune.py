"""``hppo tune``'s command line: its own settings for Hydra, the rest for the tuned command.

``hppo tune hparams_search=smc_gains hparams_search.n_trials=10 plant=acrobot episodes=5``
gives ``hparams_search...`` (and ``resume``, ``progress``, ``hydra...``, the flags) to
``tune``'s config, and ``plant=acrobot episodes=5`` to every trial's command, as the one
override ``overrides=['plant=acrobot','episodes=5']`` (:func:`tune_args`).  The
``hparams_search`` presets ran as Hydra sweeps of the command before ``hppo tune``:
:func:`hydra_args` says how they run now.
"""

from __future__ import annotations

import dataclasses
import re

#: how the search presets ran before hppo tune
_OLD = re.compile(r"^\+{0,2}hparams_search(=|\.)")


def tune_keys() -> set[str]:
    """The top-level keys of ``tune``'s own config (:class:`~hppo.config.commands.TuneConfig`)."""
    from hppo.config.commands import TuneConfig

    return {f.name for f in dataclasses.fields(TuneConfig)} | {"hydra"}


def quoted(override: str) -> str:
    r"""``override`` as one quoted element of a Hydra list, read back as typed.

    Quotes and the backslashes before them are escaped, and ``${`` (an interpolation the
    trial's config resolves, not tune's).

    >>> quoted("ppo.vf_layers=${ppo.pi_layers}")
    "'ppo.vf_layers=\\${ppo.pi_layers}'"
    """
    s = override.replace("${", "\\${")
    s = re.sub(r"(\\*)'", lambda m: m.group(1) * 2 + "\\'", s)
    s = re.sub(r"(\\+)$", lambda m: m.group(1) * 2, s)
    return f"'{s}'"


def tune_args(args: list[str]) -> list[str]:
    """``hppo tune``'s arguments for Hydra: its own, and the command's as ``overrides=[...]``.

    Raises ValueError when the command's settings come both as ``key=value`` and in an
    ``overrides=[...]`` of the command line, or for a searched key's space
    (``hparams_search.params.<dotted key>``, which Hydra cannot reach).
    """
    own: list[str] = []
    theirs: list[str] = []
    keys = tune_keys()
    for a in args:
        if a.startswith("-") or "=" not in a:  # a flag, or a flag's value (--cfg job)
            own.append(a)
            continue
        key = a.lstrip("+~").split("=", 1)[0].split("@")[0]
        if key.startswith("hparams_search.params."):
            raise ValueError(f"{a!r}: the search space is set in a preset (its keys are dotted, "
                             "e.g. controller.k): copy conf/hparams_search/<preset>.yaml to "
                             "<dir>/hparams_search/<name>.yaml and run hppo tune "
                             "'hydra.searchpath=[file://<dir>]' hparams_search=<name>")  # fmt: skip
        (own if re.split(r"[./]", key, maxsplit=1)[0] in keys else theirs).append(a)
    if not theirs:
        return own
    if any(a.lstrip("+~").startswith("overrides=") for a in own):
        raise ValueError(f"give the command's settings as key=value ({theirs[0]}) or in "
                         "overrides=[...], not both")  # fmt: skip
    return [*own, f"overrides=[{','.join(quoted(t) for t in theirs)}]"]


def hydra_args(cmd: str, args: list[str]) -> list[str]:
    """The arguments ``run_hydra`` gets for ``hppo <cmd> <args>``.

    ``tune``'s: :func:`tune_args`.  Another command's, unchanged, unless they give an
    ``hparams_search`` preset: ValueError, the line that says how it runs now.
    """
    if cmd == "tune":
        return tune_args(args)
    given = next((a for a in args if _OLD.match(a)), None)
    if given is not None:
        preset = given.partition("hparams_search=")[2] or "<preset>"
        raise ValueError(f"{given!r}: the hparams_search presets run with hppo tune, which "
                         f"names the command: hppo tune hparams_search={preset} [key=value ...] "
                         "(see hppo tune --help)")  # fmt: skip
    return args
