"""A non-editable install carries the schemas and templates the code reads at run time."""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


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


def test_installed_wheel_runs_the_compiled_rls_engine(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(target), str(wheel)], check=True, timeout=300)
    code = (
        "import json, numpy as np; from plpipe.core import _rls_kernel, rls; print(_rls_kernel.__file__);"
        "H = np.tile(np.eye(2), (50, 1, 1)); z = np.tile([1e-3, -2e-3], (50, 1));"
        "r = rls.rls_bias(H, z, 1.0, np.full(2, 1e-2)); print(json.dumps(r.theta_final.tolist()))"
    )
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"}
    lines = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path, check=True).stdout.splitlines()
    assert lines[0].startswith(str(target))
    # 50 unit measurements of each bias against the prior 1e-2 rad^2: Theta = 50 z / (50 + 100)
    np.testing.assert_allclose(json.loads(lines[1]), [1e-3 / 3, -2e-3 / 3], rtol=1e-12)
