"""Hashing evidence files: the digest handed off to a thread is the file's, as streamed."""

from __future__ import annotations

import hashlib
import random
from concurrent.futures import Future

from lensprint.worker.evidence_io import hash_file, hash_file_handing_off


def test_a_handed_off_digest_is_the_files_sha256(tmp_path):
    data = random.Random(3).randbytes((3 << 20) + 12345)  # several read chunks
    path = tmp_path / "disk.img"
    path.write_bytes(data)
    seen = []

    digest, size, head = hash_file_handing_off(path, 4096, lambda h: seen.append(h) or True)
    assert isinstance(digest, Future)
    assert digest.result() == hashlib.sha256(data).hexdigest()
    assert size == len(data) and head == data[:4096] and seen == [data[:4096]]

    kept, size, head = hash_file_handing_off(path, 64, lambda h: False)
    assert kept == hashlib.sha256(data).hexdigest() and size == len(data)
    assert hash_file(path) == (kept, len(data), data[:64])
    empty = tmp_path / "empty"
    empty.write_bytes(b"")
    assert hash_file(empty) == (hashlib.sha256(b"").hexdigest(), 0, b"")
