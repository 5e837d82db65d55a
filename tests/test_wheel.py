"""The wheel is the product: built from this checkout, installed into a fresh virtual
environment, and run from an empty folder, it finds its model, configurations and
scenarios as package data, and installs under the one import name ``robotapp``.

The fresh environment gets the wheel alone (``--no-deps``); its dependencies come from the
project's environment through a path file (no network in tests), which does not run that
environment's ``.pth`` files, so the checkout's editable install is not visible there."""

from __future__ import annotations

import os
import site
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [
            *(sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation"),
            *("-w", str(out), str(ROOT)),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (found,) = out.glob("robotapp-*.whl")
    return found


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bin/ folder of a fresh venv with the wheel installed."""
    env_dir = tmp_path_factory.mktemp("venv")
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    purelib = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    deps = [p for p in site.getsitepackages() if Path(p).is_dir()]
    (Path(purelib) / "_project_deps.pth").write_text("\n".join(deps) + "\n")
    return env_dir / "bin"


def _run(bin_dir: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["ROBOTAPP_CACHE"] = str(cwd / "cache")
    return subprocess.run(
        [str(bin_dir / args[0]), *args[1:]],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_the_wheel_carries_the_data_and_no_generic_top_level_packages(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/", 1)[0] for n in names}
    assert tops == {"robotapp", f"{wheel.name.split('-')[0]}-{wheel.name.split('-')[1]}.dist-info"}
    for data in (
        "robotapp/models/detector.onnx",
        "robotapp/models/README.md",
        "robotapp/configs/dry-run.toml",
        "robotapp/configs/robot.toml",
        "robotapp/configs/sim.toml",
        "robotapp/configs/params/synthetic.toml",
        "robotapp/configs/scenarios/walker_approaches.toml",
        "robotapp/configs/scenarios/guidance/walker.toml",
        "robotapp/configs/robotapp.service",
        "robotapp/configs/udev/90-robotapp.rules",
        "robotapp/drivers/camera.py",
        "robotapp/behaviors/guidance/machine.py",
    ):
        assert data in names, data
    assert not [n for n in names if "checkpoint" in n or n.startswith("tests/")]


def test_from_an_empty_folder_the_installed_app_runs_the_dry_run_and_a_scenario(
    installed: Path, tmp_path: Path
) -> None:
    where = _run(installed, tmp_path, "python", "-c", "import robotapp; print(robotapp.__file__)")
    assert where.returncode == 0 and str(installed.parent) in where.stdout, where
    listed = _run(installed, tmp_path, "robotapp", "config", "list")
    assert (
        listed.returncode == 0
        and "dry-run" in listed.stdout
        and "guidance/walker" in (listed.stdout)
    )
    shown = _run(installed, tmp_path, "robotapp", "config", "show", "robot")
    assert shown.returncode == 0 and "[camera]" in shown.stdout
    dry = _run(
        installed,
        tmp_path,
        "robotapp",
        "run",
        "--config",
        "dry-run",
        "--set",
        "camera.pace=fast",
    )
    assert dry.returncode == 0, dry.stderr[-3000:]
    assert "camera stream ended" in dry.stdout + dry.stderr
    sim = _run(
        installed,
        tmp_path,
        "robotapp",
        "simulate",
        "walker_approaches",
        "--quiet",
        "--set",
        "service.max_runtime_s=2",
    )
    assert sim.returncode == 0, sim.stderr[-3000:]
    assert "simulated walker_approaches.toml" in sim.stdout
    assert list(tmp_path.iterdir()) == [tmp_path / "cache"]  # nothing else written here
