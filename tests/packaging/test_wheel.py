"""A regular (non-editable) install works: the wheel carries every part and migrations."""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_wheel_installs_and_migrates(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q",
                    "-w", str(tmp_path / "dist")], check=True)
    wheel = next((tmp_path / "dist").glob("lensprint-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for required in ("lensprint/migrations/env.py", "lensprint/migrations/script.py.mako",
                     "lensprint/migrations/versions/0001_foundation.py",
                     "lensprint/worker/analysis/data/editors.txt",
                     "lensprint/plugin/report/html.py", "lensprint/plugin/cli.py"):
        assert required in names
    # Only lensprint's own namespace is claimed in site-packages.
    assert {n.split("/")[0] for n in names} <= {"lensprint", wheel.name.split("-")[0]
                                               + "-" + wheel.name.split("-")[1] + ".dist-info"}
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    _see_dependencies_of_this_environment(venv)
    subprocess.run([venv / "bin" / "pip", "install", "-q", "--no-deps", str(wheel)], check=True)
    database = tmp_path / "fresh.db"
    result = subprocess.run([venv / "bin" / "lensprint", "init"], capture_output=True,
                            text=True, cwd=tmp_path,
                            env={"LENSPRINT_DATABASE_URL": f"sqlite:///{database}",
                                 "PATH": "/usr/bin:/bin"})
    assert result.returncode == 0, result.stderr
    assert database.is_file()
    located = subprocess.run([venv / "bin" / "python", "-c",
                              "import lensprint.schema.migrate as m; print(m.migrations_directory())"],
                             capture_output=True, text=True, cwd=tmp_path, check=True)
    assert str(venv) in located.stdout


def _see_dependencies_of_this_environment(venv: Path) -> None:
    """Let ``venv`` import the dependencies installed where the tests run.

    ``--system-site-packages`` would expose the *base* interpreter's packages, which
    lack them when the tests run inside a virtual environment. A ``.pth`` line adds
    this environment's site-packages after the new venv's own, so the wheel installed
    there wins over this environment's editable lensprint (whose import hook lives in
    a ``.pth`` file that a plain path line does not execute).
    """
    site = next((venv / "lib").glob("python*/site-packages"))
    ours = {sysconfig.get_paths()[key] for key in ("purelib", "platlib")}
    (site / "test-dependencies.pth").write_text("\n".join(sorted(ours)) + "\n")
