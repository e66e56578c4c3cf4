"""The wheel holds every module and the bundled scenarios, and an installed copy finds its
scenarios outside the checkout (package data read with importlib.resources)."""
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """A wheel built from a copy of the sources (the build leaves nothing in the checkout)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("encomp", "planners", "learned", "scenarios"):
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                        "-w", str(tmp / "dist"), str(src)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    (whl,) = (tmp / "dist").glob("encomp_nav-*.whl")
    return whl


def test_wheel_has_every_module_and_the_bundled_scenarios(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for top in ("encomp", "planners", "learned"):
        for f in (ROOT / top).rglob("*.py"):
            assert f.relative_to(ROOT).as_posix() in names, f"{f.relative_to(ROOT)} is not in the wheel"
    assert {f"encomp/_scenarios/{n}.toml" for n in ("forest", "mixed", "urban")} <= names
    assert "learned/weights/critic.safetensors" in names
    assert not [n for n in names if "make_scenarios" in n]
    meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
    assert "Requires-Python: >=3.11" in zipfile.ZipFile(wheel).read(meta).decode()


def test_installed_copy_reads_its_scenarios_outside_the_checkout(wheel, tmp_path):
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = ("import encomp; from encomp.sim import load_scenario; print(encomp.__file__); "
            "print(load_scenario('forest').source); from encomp.sim import scenario_names; print(scenario_names())")
    env = {**os.environ, "PYTHONPATH": str(site)}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=elsewhere, env=env,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    file, source, names = r.stdout.splitlines()
    assert Path(file).is_relative_to(site)
    assert names == "['forest', 'mixed', 'urban']"
    assert Path(source) == site / "encomp" / "_scenarios" / "forest.toml"
