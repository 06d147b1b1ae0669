"""A worker killed in the middle of an E01 image: the same ingest again finishes the case.

The killed ingest leaves jobs running under dead processes; the rerun requeues them,
re-opens the container in its new worker processes and analyses every photo once.
"""

from __future__ import annotations

import container_images as media
import pytest
from cli_runner import run_cli
from faults import LensprintProcess, cli_env, job_counts, read_books, snapshot, wait_until

pytestmark = pytest.mark.slow


def test_ingest_of_an_e01_killed_mid_analysis_resumes(tmp_path, sqlite_url):
    names = [f"IMG_{index:04d}.JPG" for index in range(24)]
    volume = media.fat16(tmp_path / "card.fat", media.photos(31, names, size=(960, 720)), [],
                         size_mib=32)
    seized = tmp_path / "seized"
    seized.mkdir()
    media.ewf(volume.image, seized / "card")
    before = snapshot(seized)
    env = cli_env(LENSPRINT_DATABASE_URL=sqlite_url)
    assert run_cli("init", env=env).returncode == 0
    ingest = LensprintProcess(["ingest", str(seized), "--case", "e01", "--processes", "2"],
                              env, tmp_path / "ingest.log")
    try:
        def mid_run():
            counts = job_counts(sqlite_url)
            finished = counts["done"] + counts["failed"]
            return counts if finished >= 3 and counts["running"] > 0 else None

        wait_until(mid_run, 180, "analysis inside the E01 in progress", 0.05)
    finally:
        ingest.kill()
    after_kill = job_counts(sqlite_url)
    assert after_kill["running"] > 0 and after_kill["queued"] > 0

    final = run_cli("ingest", str(seized), "--case", "e01", "--processes", "2", env=env,
                    timeout=300)

    assert final.returncode == 0, final.stderr
    assert f"0 new contents, {len(names)} already in the case" in final.stdout
    assert f"case e01: {len(names)} files, {len(names)} analysed, 0 failed" in final.stdout
    read_books(sqlite_url).assert_nothing_lost_nothing_twice(len(names))
    assert snapshot(seized) == before
