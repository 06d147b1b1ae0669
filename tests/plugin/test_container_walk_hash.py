"""The container's own digest is computed while its files are walked: the record,
which carries it, still comes first, and an unreadable container is still a problem."""

from __future__ import annotations

import threading
from concurrent.futures import Future

import container_images as media

from lensprint.plugin.container_walk import ContainerRecord, MemberHashed, walk_container
from lensprint.plugin.walk import FoundPath
from lensprint.worker.evidence.background_hash import hash_in_background


def _card(tmp_path):
    volume = media.fat16(tmp_path / "card.fat", media.photos(
        61, ["IMG_0001.JPG", "IMG_0002.JPG", "IMG_0003.JPG"]), ["IMG_0002.JPG"])
    return volume, str(volume.image), volume.image.stat().st_size


def test_the_record_comes_first_with_the_digest_computed_during_the_walk(tmp_path):
    volume, path, size = _card(tmp_path)
    late: Future = Future()
    # Done only after the walk has started: the walk's events wait behind the record.
    threading.Timer(0.3, lambda: late.set_result(hash_in_background(path).result())).start()

    events = list(walk_container(path, "disk", late, size))

    assert isinstance(events[0], ContainerRecord)
    assert events[0].sha256 == events[0].segments[0]["sha256"] == \
        media.sha256(volume.image.read_bytes())
    members = {e.path for e in events[1:] if isinstance(e, MemberHashed)}
    assert members == {f"{path}!/{p}" for p in (*volume.live, *volume.deleted)}


def test_a_container_whose_digest_fails_is_a_read_failure_without_files(tmp_path):
    _, path, size = _card(tmp_path)
    failed: Future = Future()
    failed.set_exception(OSError(5, "Input/output error"))

    events = list(walk_container(path, "disk", failed, size))

    assert [(type(e), e.error_code) for e in events] == [(FoundPath, "read_failed")]
    assert "Input/output error" in events[0].error
