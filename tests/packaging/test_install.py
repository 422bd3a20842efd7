"""A plain (non-editable) install puts only ``hppo`` in site-packages and finds its configs."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_wheel_holds_only_hppo_and_its_configs(tmp_path: Path) -> None:
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
         str(ROOT), "-w", str(tmp_path)],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    (wheel,) = tmp_path.glob("hppo-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names if not n.startswith("hppo-")}
    assert top == {"hppo"}  # no generic top-level `cli` or `conf`
    assert "hppo/cli/main.py" in names
    yamls = {n for n in names if n.endswith(".yaml")}
    expected = {
        f"hppo/conf/{p.relative_to(ROOT / 'conf')}" for p in (ROOT / "conf").rglob("*.yaml")
    }
    assert yamls == expected
    # every package of the source tree made it into the wheel
    for init in (ROOT / "hppo").rglob("__init__.py"):
        assert f"hppo/{init.relative_to(ROOT / 'hppo')}" in names

    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site),
         str(wheel)],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = (
        "import hppo, hppo.cli.main as m; from hppo.config.commands import register_configs;"
        "from hydra import compose, initialize_config_module; register_configs();"
        "ctx = initialize_config_module('hppo.conf', version_base='1.3'); ctx.__enter__();"
        "cfg = compose('evaluate', overrides=['plant=acrobot']);"
        "print(hppo.__file__); print(cfg.plant.name)"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    r = subprocess.run([sys.executable, "-c", code], cwd=elsewhere, env=env,
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    where, plant = r.stdout.split()
    assert where.startswith(str(site)) and plant == "acrobot"
    cmd = [sys.executable, "-m", "hppo.cli.main", "linearize", "plant=acrobot"]
    r = subprocess.run(cmd, cwd=elsewhere, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (elsewhere / "outputs" / "linearize").is_dir()
