"""`pip install .` from a built wheel works: the wheel, installed alone into a fresh venv, carries
the package data (scenario specs S0-S5, the SUMO network and vTypes, the console's page) and runs
`python -m hiril.demo` without the checkout.

Isolation: the wheel is built from a copy of the sources in tmp_path (a stale build/ of the
checkout cannot leak in), installed with --no-deps --no-index into a venv in tmp_path, and every
command runs from tmp_path with no PYTHONPATH. The dependencies (torch, libsumo, ...) come from the
environment running this test through one line of a .pth file in the new venv: a .pth line is
only appended to sys.path, the .pth files inside that directory (the editable install's finder)
are not processed, so `import hiril` finds the wheel's copy; the test asserts that it does.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from importlib.metadata import version
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np

REPO = Path(__file__).resolve().parents[2]
BUILD_INPUTS = ("pyproject.toml", "README.md", "LICENSE", "hiril")
"""What the build reads: the metadata, the readme and licence it embeds, the package."""
DATA_DIRS = ("hiril/sumo_scenarios", "hiril/console/static")
"""Directories of files the code opens at run time; every file in them must ship."""

PROBE = r"""
import asyncio, json, sys
import hiril
from hiril.console.config import ConsoleConfig
from hiril.console.server import STATIC, ConsoleServer
from hiril.env.scenario import load_scenario, scenario_dir

async def get(paths):
    from aiohttp.test_utils import TestClient, TestServer
    async with TestClient(TestServer(ConsoleServer(ConsoleConfig(), "con-wheel").app)) as client:
        out = {}
        for p in paths:
            r = await client.get(p)
            out[p] = [r.status, len(await r.read())]
        return out

specs = {f"s{i}": load_scenario(i) for i in range(6)}
print(json.dumps({
    "hiril": hiril.__file__, "sys_path": sys.path, "static": str(STATIC), "scenario_dir": str(scenario_dir()),
    "spec_files": sorted({str(p) for s in specs.values() for p in (s.path, s.network, s.additional)}),
    "names": [s.name for s in specs.values()],
    "http": asyncio.run(get(["/", "/static/console.js", "/static/console.css"])),
}))
"""


def _run(args: list[str], cwd: Path, env: dict[str, str], timeout: float = 120) -> str:
    out = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{' '.join(args)} exited {out.returncode}\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out.stdout


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts}


def test_the_wheel_alone_runs_the_demo_and_finds_scenarios_and_console_page(tmp_path: Path) -> None:
    assert int(version("setuptools").split(".")[0]) >= 77, (
        f"setuptools {version('setuptools')} here; the wheel build needs >= 77: install the [dev] extra")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "HIRIL_SCENARIO_DIR")}
    env.update(PIP_DISABLE_PIP_VERSION_CHECK="1", PIP_NO_INPUT="1", MPLCONFIGDIR=str(tmp_path / "mpl"))
    src, work, venv = tmp_path / "src", tmp_path / "work", tmp_path / "venv"
    src.mkdir()
    work.mkdir()
    for name in BUILD_INPUTS:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(path, src / name)

    # The backend is installed here, so no isolated build env (which would download setuptools).
    _run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "--no-build-isolation", "--no-index",
          "-w", str(tmp_path / "dist"), "-q"], cwd=work, env=env)
    (wheel,) = (tmp_path / "dist").glob("hiril-*.whl")

    _run([sys.executable, "-m", "venv", str(venv)], cwd=work, env=env)
    py = str(venv / "bin" / "python")
    _run([py, "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel)], cwd=work, env=env)
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=work,
                     env=env).strip())
    # Written after the install: the new venv's pip never sees (nor uninstalls) this env's hiril.
    deps = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))  # this env's, in order
    (site / "hiril-test-deps.pth").write_text("".join(f"{d}\n" for d in deps))

    installed = site / "hiril"
    for d in DATA_DIRS:
        missing = _files(REPO / d) - _files(site / d)
        assert not missing, f"{d}: not in the wheel: {sorted(missing)} (their suffix: [tool.setuptools.package-data])"
    modules = {p for p in _files(REPO / "hiril") if p.endswith(".py")} - _files(installed)
    assert not modules, f"modules missing from the wheel: {sorted(modules)}"

    probe = json.loads(_run([py, "-c", PROBE], cwd=work, env=env).strip().splitlines()[-1])
    assert Path(probe["hiril"]).parent == installed, f"imported {probe['hiril']}, not the wheel's copy"
    assert str(REPO) not in probe["sys_path"] and str(src) not in probe["sys_path"], probe["sys_path"]
    for key in ("static", "scenario_dir"):
        assert Path(probe[key]).is_relative_to(installed), f"{key} = {probe[key]} lies outside the installed package"
    assert all(Path(p).is_relative_to(installed) for p in probe["spec_files"]), probe["spec_files"]
    assert probe["names"] == [f"s{i}" for i in range(6)]
    assert all(status == 200 and size > 100 for status, size in probe["http"].values()), probe["http"]

    out = _run([py, "-m", "hiril.demo", "--scenario", "0", "--out", "demo.png"], cwd=work, env=env, timeout=180)
    summary = json.loads(out.strip().splitlines()[-1])
    png = work / "demo.png"
    assert summary["scenario"] == "s0" and summary["steps"] > 10, summary
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = mpimg.imread(png)  # [H, W, 4]: the road, grass, lane lines, cars and the ego's trail
    assert image.shape[0] >= 100 and image.shape[1] >= 100, image.shape
    assert len(np.unique(image.reshape(-1, image.shape[-1]), axis=0)) >= 5, "the demo PNG is (nearly) blank"
