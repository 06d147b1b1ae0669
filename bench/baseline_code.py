"""A package of lensprint as it was at another git revision, importable beside the current one.

A speed-up meant to leave results unchanged is checked and timed against the
code it replaces in one run: :func:`load_package` extracts the package's folder
at that revision (``git archive``) into a work directory, renames it and its
absolute imports of itself, and imports it.  Imports of other lensprint packages
stay on the current code.
"""

from __future__ import annotations

import importlib
import io
import subprocess
import sys
import tarfile
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]


def load_package(revision: str, folder: str, workdir: Path) -> ModuleType:
    """The package in ``folder`` (e.g. ``worker/analysis/kharrazi``) at ``revision``,
    imported as ``<last part>_baseline`` from ``workdir``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision, folder],
                             check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(workdir, filter="data")
    dotted = "lensprint." + folder.replace("/", ".")
    name = f"{folder.rsplit('/', 1)[-1]}_baseline"
    package = workdir / name
    (workdir / folder).rename(package)
    for module in package.glob("*.py"):
        module.write_text(module.read_text().replace(dotted, name))
    sys.path.insert(0, str(workdir))
    return importlib.import_module(name)
