"""Ingest of disk images and archives end to end: walk, deleted files, worker, report.

The media are built by the real tools (tests/container_images.py): an MBR card with
a FAT16 and an ext4 partition, each with a deleted JPEG, as raw, E01 and split E01,
and a ZIP of a folder. The embedded worker re-reads every file through its container.
"""

from __future__ import annotations

import hashlib
import json
import shutil

import container_images as media
from cli_runner import run_cli
from sqlalchemy import select

from lensprint.plugin import api
from lensprint.schema.containers import ContainerEvidence
from lensprint.schema.database import make_engine, session_factory
from lensprint.schema.evidence import CaseItem, EvidenceFile, IngestProblem
from lensprint.schema.jobs import AnalysisJob, JobStatus


def snapshot(root):
    """Bytes, mtime and ctime (ns) of every file under ``root``: any write shows."""
    return {p: (p.read_bytes(), p.stat().st_mtime_ns, p.stat().st_ctime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


def _books(url):
    engine = make_engine(url)
    try:
        with session_factory(engine)() as session:
            files = {f.id: f.sha256 for f in session.scalars(select(EvidenceFile))}
            items = {i.source_path: i for i in session.scalars(select(CaseItem))}
            jobs = {j.file_id: j for j in session.scalars(select(AnalysisJob))}
            containers = {c.path: c for c in session.scalars(select(ContainerEvidence))}
            problems = [(p.path, p.code, p.message)
                        for p in session.scalars(select(IngestProblem))]
            for item in items.values():
                session.expunge(item)
            for container in containers.values():
                session.expunge(container)
            return files, items, jobs, containers, problems
    finally:
        engine.dispose()


def _assert_card_found(url, card, container, items, files, jobs):
    live, deleted = card.expected(container)
    for path, data in {**live, **deleted}.items():
        assert path in items, f"{path} not registered; got {sorted(items)}"
        item = items[path]
        assert files[item.file_id] == media.sha256(data)
        assert item.deleted == (path in deleted)
        assert item.inode is not None and item.inode > 0
        job = jobs[item.file_id]
        assert job.status == JobStatus.DONE, (path, job.error_code, job.error_reason)


def test_e01_split_e01_raw_and_zip_walked_with_deleted_files(tmp_path, sqlite_url):
    card = media.sd_card(tmp_path / "build")
    seized = tmp_path / "seized"
    seized.mkdir()
    e01 = media.ewf(card.disk, seized / "card")
    split = media.ewf(card.disk, seized / "split", segment_bytes=1 << 20, compression="none")
    assert len(e01) == 1 and len(split) >= 3
    raw = seized / "card.dd"
    shutil.copy(card.disk, raw)
    phone = media.photos(9, ["DCIM/Camera/P_0001.jpg", "DCIM/Camera/P_0002.jpg"])
    media.zip_of(seized / "phone.zip", {**phone, "notes.txt": b"not a photo"})
    before = snapshot(seized)
    api.init_database(sqlite_url)

    first = api.ingest([seized], "card", database_url=sqlite_url, processes=1)

    files, items, jobs, containers, problems = _books(sqlite_url)
    assert problems == []
    for container in (e01[0], split[0], raw):
        _assert_card_found(sqlite_url, card, container, items, files, jobs)
    for name, data in phone.items():
        item = items[f"{seized / 'phone.zip'}!/{name}"]
        assert files[item.file_id] == media.sha256(data) and not item.deleted
        assert jobs[item.file_id].status == JobStatus.DONE
    assert not any(path.startswith(str(seized / "split.E02")) for path in items)
    assert first.summary.containers == 4 and first.summary.deleted == 6
    assert first.summary.skipped >= 1 + (len(split) - 1)  # notes.txt, the later segments

    ewf_row = containers[str(e01[0])]
    assert ewf_row.kind == "ewf" and ewf_row.volume_system == "dos"
    assert ewf_row.verification == "verified"
    assert ewf_row.acquisition["case_number"] == "CASE-16"
    assert ewf_row.acquisition["examiner_name"] == "Test Examiner"
    assert ewf_row.stored_md5 == hashlib.md5(card.disk.read_bytes()).hexdigest()
    assert ewf_row.sha256 == media.sha256(e01[0].read_bytes())
    assert ewf_row.files_found == 6 and ewf_row.deleted_found == 2
    split_row = containers[str(split[0])]
    assert [s["name"] for s in split_row.segments] == [p.name for p in split]
    assert [s["sha256"] for s in split_row.segments] == [media.sha256(p.read_bytes())
                                                         for p in split]
    assert split_row.verification == "verified"
    assert containers[str(raw)].verification == "no_stored_hash"
    assert containers[str(seized / "phone.zip")].kind == "zip"

    second = api.ingest([seized], "card", database_url=sqlite_url, processes=1)
    assert second.summary.new_files == 0
    assert second.summary.already_in_case == first.summary.registered
    files2, items2, jobs2, containers2, _ = _books(sqlite_url)
    assert (len(files2), len(items2), len(jobs2), len(containers2)) == \
        (len(files), len(items), len(jobs), len(containers))
    assert snapshot(seized) == before  # bytes, mtime and ctime of every container

    rows = json.loads(run_cli("report", "--case", "card", "--format", "json",
                              env={"LENSPRINT_DATABASE_URL": sqlite_url}).stdout)
    _, deleted = card.expected(e01[0])
    deleted_digests = {media.sha256(d) for d in deleted.values()}
    assert {r["sha256"] for r in rows if r["deleted"]} == deleted_digests


def test_cli_no_verify_is_stated_in_the_report(tmp_path, sqlite_url):
    card = media.sd_card(tmp_path / "build", seed=21)
    e01 = media.ewf(card.disk, tmp_path / "card")
    env = {"LENSPRINT_DATABASE_URL": sqlite_url}
    assert run_cli("init", env=env).returncode == 0
    result = run_cli("ingest", str(e01[0]), "--case", "nv", "--no-verify", "--processes", "1",
                     env=env)
    assert result.returncode == 0, result.stderr
    assert "1 containers walked (2 deleted files registered)" in result.stdout
    out = tmp_path / "report.html"
    assert run_cli("report", "--case", "nv", "--format", "html", "--out", str(out),
                   env=env).returncode == 0
    text = out.read_text()
    assert "verification SKIPPED at ingest (--no-verify)" in text
    assert "CASE-16" in text and "Test Examiner" in text


def test_ewf_verification_streams_with_progress(tmp_path, sqlite_url):
    from lensprint.plugin.ingest import register_paths

    card = media.sd_card(tmp_path / "build", seed=33)
    e01 = media.ewf(card.disk, tmp_path / "card")[0]
    api.init_database(sqlite_url)
    calls = []
    engine = make_engine(sqlite_url)
    try:
        register_paths(session_factory(engine), [e01], "progress",
                       on_verify=lambda path, done, total: calls.append((path, done, total)))
    finally:
        engine.dispose()
    size = card.disk.stat().st_size
    assert len(calls) >= 2 and all(c[0] == str(e01) and c[2] == size for c in calls)
    assert [c[1] for c in calls] == sorted(c[1] for c in calls) and calls[-1][1] == size


def test_carving_finds_a_jpeg_whose_directory_entry_is_gone(tmp_path, sqlite_url):
    volume = media.fat16(tmp_path / "card.img", media.photos(41, ["IMG_0001.JPG",
                                                                   "IMG_0002.JPG"]),
                         ["IMG_0001.JPG"])
    image = bytearray(volume.image.read_bytes())
    entry = image.find(b"\xe5MG_0001JPG")  # the deleted 8.3 directory entry
    assert entry > 0
    image[entry:entry + 32] = bytes(32)  # the name is gone, the clusters are not
    volume.image.write_bytes(bytes(image))
    lost = volume.deleted["DCIM/_MG_0001.JPG"]
    api.init_database(sqlite_url)

    plain = api.ingest([volume.image], "plain", database_url=sqlite_url, processes=1)
    carved = api.ingest([volume.image], "carved", database_url=sqlite_url, processes=1,
                        carve=True)

    assert plain.summary.carved == 0 and carved.summary.carved == 1
    files, items, jobs, _, problems = _books(sqlite_url)
    assert problems == []
    hits = [i for path, i in items.items() if "$carved" in path]
    assert len(hits) == 1  # the live JPEG's blocks are claimed: not carved twice
    item = hits[0]
    offset = image.find(lost)
    assert item.source_path == f"{volume.image}!/$carved/{offset}.jpg"
    assert item.carved and not item.deleted and files[item.file_id] == media.sha256(lost)
    assert jobs[item.file_id].status == JobStatus.DONE  # the worker read it back


def test_container_rows_on_sqlite_and_postgresql(tmp_path, database_url):
    from lensprint.plugin.ingest import register_paths

    volume = media.fat16(tmp_path / "card.img", media.photos(51, ["IMG_0001.JPG",
                                                                   "IMG_0002.JPG"]),
                         ["IMG_0002.JPG"])
    e01 = media.ewf(volume.image, tmp_path / "card")[0]
    api.init_database(database_url)
    engine = make_engine(database_url)
    try:
        summary = register_paths(session_factory(engine), [e01], "pg")
        again = register_paths(session_factory(engine), [e01], "pg")
        with session_factory(engine)() as session:
            row = session.scalar(select(ContainerEvidence))
            assert row.acquisition["case_number"] == "CASE-16"
            assert row.segments[0]["sha256"] == media.sha256(e01.read_bytes())
            assert row.verification == "verified" and row.volume_system is None
            deleted = session.scalar(select(CaseItem).where(CaseItem.deleted))
            assert deleted.source_path == f"{e01}!/DCIM/_MG_0002.JPG"
    finally:
        engine.dispose()
    assert summary.registered == 2 and summary.deleted == 1
    assert again.new_files == 0 and again.already_in_case == 2


def test_table_and_json_reports_show_each_container(tmp_path, sqlite_url, monkeypatch):
    from lensprint.plugin.ingest import register_paths

    card = media.sd_card(tmp_path / "build", seed=61)
    seized = tmp_path / "seized"
    seized.mkdir()
    e01 = media.ewf(card.disk, seized / "card")[0]
    split = media.ewf(card.disk, tmp_path / "split", segment_bytes=1 << 20, compression="none")
    (seized / "missing").mkdir()
    shutil.copy(split[0], seized / "missing" / split[0].name)  # no .E02 and after
    broken = media.photos(62, ["a.jpg"])
    media.zip_of(tmp_path / "inner.zip", broken)
    media.zip_of(seized / "phone.zip", {
        "DCIM/IMG_0100.JPG": media.photos(63, ["x"])["x"],
        "backup/inner.zip": (tmp_path / "inner.zip").read_bytes()[:200]})  # cut short
    api.init_database(sqlite_url)
    engine = make_engine(sqlite_url)
    try:
        register_paths(session_factory(engine), [seized], "report")
    finally:
        engine.dispose()

    monkeypatch.setenv("COLUMNS", "200")
    table = api.report("report", "table", database_url=sqlite_url)
    lines = table.splitlines()
    card_line = next(line for line in lines if line.startswith(f"container: {e01}:"))
    assert f"sha256 {media.sha256(e01.read_bytes())}" in card_line
    assert f"{e01.stat().st_size} bytes" in card_line and "dos partitions" in card_line
    assert "stored hash verified (MD5 " in card_line
    assert "6 files found, 2 deleted, 0 failures" in card_line
    zip_line = next(line for line in lines if line.startswith(f"container: {seized}/phone.zip:"))
    assert "zip;" in zip_line and "1 files found, 0 deleted, 1 failures" in zip_line
    assert f"  failed: {seized}/phone.zip!/backup/inner.zip: corrupt_archive: " in table
    missing = seized / "missing" / split[0].name
    assert f"container: {missing} could not be opened" in lines
    assert f"  failed: {missing}: ewf_incomplete: " in table

    out = tmp_path / "report.json"
    rows = json.loads(api.report("report", "json", database_url=sqlite_url, out=out))
    by_path = {row["path"]: row for row in rows}
    live, deleted = card.expected(e01)
    assert all(by_path[p]["containers"] == [str(e01)] for p in {**live, **deleted})
    assert by_path[f"{seized}/phone.zip!/DCIM/IMG_0100.JPG"]["containers"] == \
        [f"{seized}/phone.zip"]
    sidecar = json.loads(out.with_name("report.json.provenance.json").read_text())
    records = {r["path"]: r for r in sidecar["containers"]}
    assert set(records) == {str(e01), f"{seized}/phone.zip", str(missing)}
    card_record = records[str(e01)]
    assert (card_record["kind"], card_record["verification"], card_record["files_found"],
            card_record["deleted_found"]) == ("ewf", "verified", 6, 2)
    assert card_record["sha256"] == media.sha256(e01.read_bytes())
    assert card_record["acquisition"]["case_number"] == "CASE-16"
    assert [f["code"] for f in records[f"{seized}/phone.zip"]["failures"]] == \
        ["corrupt_archive"]
    assert records[str(missing)]["kind"] is None
    assert records[str(missing)]["failures"][0]["code"] == "ewf_incomplete"


def test_a_deleted_ntfs_photo_in_a_compressed_e01_is_registered_and_analysed(tmp_path,
                                                                             sqlite_url):
    photos = media.photos(71, ["IMG_0001.JPG", "IMG_0002.JPG"], size=(640, 480))
    volume = media.ntfs(tmp_path / "p1.ntfs", photos, ["IMG_0001.JPG"])
    disk = tmp_path / "laptop.dd"
    media.mbr_disk(disk, [(volume.image, "7")])
    e01 = media.ewf(disk, tmp_path / "laptop")[0]
    api.init_database(sqlite_url)

    result = api.ingest([e01], "ntfs", database_url=sqlite_url, processes=1)

    assert result.summary.deleted == 1
    files, items, jobs, containers, problems = _books(sqlite_url)
    assert problems == [] and containers[str(e01)].verification == "verified"
    for name, data in photos.items():
        item = items[f"{e01}!/p1/{name}"]
        assert files[item.file_id] == media.sha256(data)
        assert item.deleted == (name == "IMG_0001.JPG") and item.inode >= 64
        job = jobs[item.file_id]
        assert job.status == JobStatus.DONE, (name, job.error_code, job.error_reason)


def test_a_deleted_ntfs_photo_whose_folder_is_gone_is_registered_under_orphan_files(
        tmp_path, sqlite_url):
    kept = media.photos(72, ["IMG_0003.JPG"], size=(640, 480))
    gone = media.photos(73, ["IMG_0004.JPG", "IMG_0005.JPG"], size=(640, 480))
    volume = media.ntfs_folder_gone(tmp_path / "p1.ntfs", kept, gone)
    disk = tmp_path / "laptop.dd"
    media.mbr_disk(disk, [(volume.image, "7")])
    e01 = media.ewf(disk, tmp_path / "laptop")[0]
    api.init_database(sqlite_url)

    result = api.ingest([e01], "orphans", database_url=sqlite_url, processes=1)

    files, items, jobs, containers, problems = _books(sqlite_url)
    assert problems == [] and containers[str(e01)].verification == "verified"
    expected = {**{f"{e01}!/p1/{p}": (d, False) for p, d in volume.live.items()},
                **{f"{e01}!/p1/{p}": (d, True) for p, d in volume.deleted.items()}}
    assert set(expected) <= set(items), sorted(items)
    for path, (data, deleted) in expected.items():
        item = items[path]
        assert files[item.file_id] == media.sha256(data) and item.deleted == deleted, path
        # The worker found it again through its $OrphanFiles path and analysed it.
        job = jobs[item.file_id]
        assert job.status == JobStatus.DONE, (path, job.error_code, job.error_reason)
    assert result.summary.deleted == len(gone)
