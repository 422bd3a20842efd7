"""``hppo <command> --help``: the page is read without Hydra, so check it against Hydra."""

from __future__ import annotations

from typing import Any

import pytest
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from hppo.cli import help as cli_help
from hppo.cli.main import TASKS, main
from hppo.config.commands import register_configs


def _composed(command: str, overrides: list[str]) -> Any:
    register_configs()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module("hppo.conf", version_base="1.3"):
            return compose(command, overrides=overrides, return_hydra_config=True)
    finally:
        GlobalHydra.instance().clear()


@pytest.mark.parametrize("command", sorted(TASKS))
@pytest.mark.parametrize("overrides", [[], ["seed=3", "plant=acrobot"]])
def test_help_shows_what_hydra_composes(command: str, overrides: list[str]) -> None:
    """Every group default and every setting on the page is the composed config's value."""
    ok = [o for o in overrides if o.split("=")[0] in _composed(command, []) or
          o.split("=")[0] in {g for g, _, _ in cli_help.shown_groups(command)}]  # fmt: skip
    cfg = _composed(command, ok)
    given = dict(o.split("=", 1) for o in ok)
    choices = cfg.hydra.runtime.choices
    groups = cli_help.shown_groups(command, given)
    assert groups, command
    for group, options, chosen in groups:
        assert chosen == choices.get(group), (command, group)
        assert not [o for o in options if o.startswith("schema_")]
        assert chosen is None or chosen in options
    ours = OmegaConf.to_container(cfg, resolve=False)
    shown = cli_help.shown_settings(command, given)
    keys = [s.key for s in shown]
    # every top-level key of the composed config is on the page, as a setting or a group
    assert set(ours) - {"hydra"} - {g for g, _, _ in groups} == set(keys), command
    assert {g for g, _, c in groups if c} <= set(ours), command
    for s in shown:
        value = ours[s.key]
        if isinstance(value, dict):
            assert s.value == "{...}" and f"{s.key}.<key>" in s.doc, s
        else:
            assert s.value == cli_help._yaml_text(value), (command, s.key)


def test_help_page_is_printed_without_running(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--help", "plant=cartpole", "total_steps=5"]) == 0
    page = capsys.readouterr().out
    assert page.startswith("usage: hppo train ")
    assert "cartpole (chosen)" in page and "acrobot," in page
    assert "total_steps=5" in page and "(given; default null)" in page
    assert "schema_" not in page and "powered by Hydra" not in page
    # the field's own doc, from the schema's #: comment
    assert "tqdm progress bar" in page


def test_hydra_help_is_still_hydras(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["linearize", "--hydra-help"])
    assert e.value.code in (0, None)
    assert "Hydra" in capsys.readouterr().out
