"""A non-editable install carries the schemas and templates the code reads at run time."""

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
KERNELS = ("_rls_kernel", "_kinematics_kernel", "_fusion_kernel", "_extremes_kernel")  # the compiled extensions, all optional


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--wheel-dir", str(out), str(ROOT)],
        check=True, capture_output=True, timeout=300,
    )
    (path,) = out.glob("plpipe-*.whl")
    return path


def test_wheel_ships_schemas_and_templates(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    schemas = {p.name for p in (ROOT / "schemas").glob("*.schema.json")}
    assert {f"plpipe/schemas/{name}" for name in schemas} <= names
    assert {"plpipe/report/templates/report.html", "plpipe/report/templates/report.css"} <= names
    assert any(n.endswith("entry_points.txt") for n in names)


def test_installed_wheel_validates_a_config(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(target), str(wheel)], check=True, timeout=300)
    code = "import plpipe.io.schemas as s; print(s.__file__); print(s.load_schema('experiment')['title'])"
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path, check=True).stdout
    assert str(target) in out and "experiment.toml" in out


RLS_PROGRAM = (  # prints where the kernel comes from, which kernel runs and Theta_N of a tiny problem
    "import json, numpy as np; from plpipe.core import rls; from plpipe.core.rls_kernel import selected_kernel;"
    "H = np.tile(np.eye(2), (50, 1, 1)); z = np.tile([1e-3, -2e-3], (50, 1));"
    "r = rls.rls_bias(H, z, 1.0, np.full(2, 1e-2)); print(rls.__file__); print(selected_kernel().kernel);"
    "print(json.dumps(r.state.theta.tolist()))"
)
# 50 unit measurements of each bias against the prior 1e-2 rad^2: Theta = 50 z / (50 + 100)
RLS_THETA = [1e-3 / 3, -2e-3 / 3]
KINEMATICS_PROGRAM = (  # then whether the compiled kinematics runs, and the tip of a two-link arm bent 90 degrees
    ";from plpipe.core.kinematics import forward_kinematics; from plpipe.core.kinematics_kernel import compiled_kernel;"
    "x, y, _ = forward_kinematics(np.array([[0.0, np.pi / 2]]), (1.0, 0.5)); print(compiled_kernel() is not None);"
    "print(json.dumps([x[0], y[0]]))"
)
TIP = [1.0, 0.5]  # [m] link 1 along x, link 2 straight up from its end


def _run_installed(wheel, tmp_path):
    """Install the wheel into a fresh folder and run RLS_PROGRAM from it; its output lines."""
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(target), str(wheel)], check=True, timeout=300)
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"}
    lines = subprocess.run([sys.executable, "-c", RLS_PROGRAM + KINEMATICS_PROGRAM], capture_output=True, text=True, env=env, cwd=tmp_path, check=True).stdout.splitlines()
    assert lines[0].startswith(str(target))
    return lines


def test_installed_wheel_runs_the_compiled_rls_engine(wheel, tmp_path):
    names = zipfile.ZipFile(wheel).namelist()
    assert all(any(f"/{kernel}." in name and name.endswith(".so") for name in names) for kernel in KERNELS)
    lines = _run_installed(wheel, tmp_path)
    assert lines[1] == "compiled"
    np.testing.assert_allclose(json.loads(lines[2]), RLS_THETA, rtol=1e-12)
    assert lines[3] == "True"
    np.testing.assert_allclose(json.loads(lines[4]), TIP, rtol=0, atol=1e-15)


def _fresh_source(folder):
    """What a build reads, copied without the repository's build/ (pip builds in the tree, and would reuse its objects)."""
    folder.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy(ROOT / name, folder / name)
    shutil.copytree(ROOT / "schemas", folder / "schemas")
    shutil.copytree(ROOT / "pipeline", folder / "pipeline", symlinks=True, ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.egg-info"))
    return folder


@pytest.mark.slow
def test_without_a_compiler_the_wheel_builds_and_runs_the_numpy_kernel(tmp_path):
    out = tmp_path / "wheel"
    env = {**os.environ, "CC": "/bin/false"}  # every compile fails, as on a machine without gcc
    source = _fresh_source(tmp_path / "source")
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-v", "--no-deps", "--wheel-dir", str(out), str(source)],
        capture_output=True, text=True, timeout=300, env=env,
    )
    assert build.returncode == 0, build.stderr[-2000:]
    for kernel in KERNELS:  # the optional extensions
        assert f'building extension "plpipe.core.{kernel}" failed' in build.stdout + build.stderr
    (wheel,) = out.glob("plpipe-*.whl")
    assert not any(name.endswith(".so") for name in zipfile.ZipFile(wheel).namelist())
    lines = _run_installed(wheel, tmp_path)
    assert lines[1] == "numpy"
    np.testing.assert_allclose(json.loads(lines[2]), RLS_THETA, rtol=1e-12)
    assert lines[3] == "False"
    np.testing.assert_allclose(json.loads(lines[4]), TIP, rtol=0, atol=1e-15)
