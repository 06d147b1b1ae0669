"""The shared query of schema.jobs: which files are analysed at a version."""

from __future__ import annotations

from sqlalchemy import select

from lensprint.schema.database import make_engine, session_factory, transaction
from lensprint.schema.evidence import EvidenceFile
from lensprint.schema.jobs import AnalysisJob, JobStatus, done_file_ids
from lensprint.schema.migrate import upgrade_to_head


def test_done_file_ids_keeps_only_done_jobs_of_the_version_among_the_files(sqlite_url):
    engine = make_engine(sqlite_url)
    upgrade_to_head(engine)
    factory = session_factory(engine)
    jobs = {"done": ("v2", JobStatus.DONE), "failed": ("v2", JobStatus.FAILED),
            "running": ("v2", JobStatus.RUNNING), "old": ("v1", JobStatus.DONE),
            "outside": ("v2", JobStatus.DONE)}
    ids = {}
    with transaction(factory) as session:
        for index, (name, (version, status)) in enumerate(jobs.items()):
            evidence = EvidenceFile(sha256=f"{index:064x}", size_bytes=1, first_path=name)
            session.add(evidence)
            session.flush()
            session.add(AnalysisJob(file_id=evidence.id, algorithm_version=version,
                                    status=status, source_path=name))
            ids[name] = evidence.id
    among = [i for name, i in ids.items() if name != "outside"]
    with factory() as session:
        assert session.scalars(done_file_ids(among, "v2")).all() == [ids["done"]]
        # A select of ids nests as well as a list does.
        nested = select(EvidenceFile.id).where(EvidenceFile.first_path != "outside")
        assert session.scalars(done_file_ids(nested, "v2")).all() == [ids["done"]]
        assert session.scalars(done_file_ids(among, "v1")).all() == [ids["old"]]
    engine.dispose()
