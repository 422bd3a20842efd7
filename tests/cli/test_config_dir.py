"""``hppo <command> --config-dir DIR``: the first checks see the configs the task sees."""

from __future__ import annotations

from pathlib import Path

import pytest

from hppo.cli.preflight import preflight, split_args
from hppo.config.commands import register_configs


@pytest.fixture(scope="module", autouse=True)
def _schemas() -> None:
    register_configs()


def _conf(tmp_path: Path) -> Path:
    """A config folder with two plants of its own, one with a negative mass.

    (Hydra searches the folder after hppo's configs: a ``plant/cartpole.yaml`` there would
    not shadow hppo's.)
    """
    (tmp_path / "conf" / "plant").mkdir(parents=True)
    (tmp_path / "conf" / "plant" / "heavy.yaml").write_text(
        "defaults:\n  - schema_cartpole\n  - _self_\npreset: paper\npole_mass: -1\n"
    )
    (tmp_path / "conf" / "plant" / "light.yaml").write_text(
        "defaults:\n  - schema_cartpole\n  - _self_\npreset: paper\npole_mass: 0.3\n"
    )
    return tmp_path / "conf"


def test_flag_values_are_not_overrides() -> None:
    flags, plain = split_args(["-cd", "a/b", "plant=x", "--config-name=evaluate", "-m", "s=1"])
    assert flags == {"--config-dir": "a/b", "--config-name": "evaluate", "-m": None}
    assert plain == ["plant=x", "s=1"]


@pytest.mark.parametrize("form", ["--config-dir {}", "--config-dir={}", "-cd {}"])
def test_the_folders_config_is_checked(tmp_path: Path, form: str) -> None:
    conf = _conf(tmp_path)
    args = [*form.format(conf).split(), "plant=heavy", f"hydra.run.dir={tmp_path / 'r'}"]
    problem = preflight("evaluate", args, {})
    assert problem is not None and "pole_mass must be finite and > 0" in problem
    assert not (tmp_path / "r").exists()  # refused: no folder


def test_a_new_option_composes_and_is_checked(tmp_path: Path) -> None:
    conf = _conf(tmp_path)
    found: dict[str, Path] = {}
    ok = ["-cd", str(conf), "plant=light", "controller=lqr", "task=balance",
          f"hydra.run.dir={tmp_path / 'r'}"]  # fmt: skip
    assert preflight("evaluate", ok, found) is None
    assert found["run"] == tmp_path / "r"  # reserved for the run
    bad = ["-cd", str(conf), "plant=light", "plant.pole_mass=-2",
           f"hydra.run.dir={tmp_path / 'r2'}"]  # fmt: skip
    assert "got -2.0" in str(preflight("evaluate", bad, {}))
    unknown = preflight("evaluate", ["-cd", str(conf), "plant=nope"], {})
    assert unknown is not None and "heavy, light" in unknown  # the folder's options too


def test_a_missing_config_dir_is_one_line(tmp_path: Path) -> None:
    problem = preflight("evaluate", ["--config-dir", str(tmp_path / "nope")], {})
    assert problem is not None and "is not a folder" in problem and "\n" not in problem
