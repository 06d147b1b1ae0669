"""Settings shared by every worker process, read from the environment."""

from __future__ import annotations

import os
from dataclasses import dataclass

BROKER_URL_ENV = "LENSPRINT_BROKER_URL"
FINGERPRINT_CACHE_ENV = "LENSPRINT_FINGERPRINT_CACHE_MB"


def _int_env(name: str, default: int) -> int:
    raw = os.environ.get(name)
    if raw is None or raw.strip() == "":
        return default
    try:
        return int(raw)
    except ValueError as exc:
        raise ValueError(f"{name} must be an integer, got {raw!r}") from exc


@dataclass(frozen=True)
class WorkerLimits:
    """Per-task limits that keep one hostile file from stalling or killing the pool.

    Attributes
    ----------
    max_pixels : int
        Images whose header claims more pixels are rejected before decoding.
    max_file_bytes : int
        Larger files are not read into memory.
    time_limit_s : int
        Wall-clock limit of one analysis.
    memory_limit_mb : int
        Address-space limit of a worker process (0 = none).
    """

    max_pixels: int = 100_000_000
    max_file_bytes: int = 1 << 30
    time_limit_s: int = 120
    memory_limit_mb: int = 6144

    @classmethod
    def from_env(cls) -> WorkerLimits:
        """Read ``LENSPRINT_MAX_PIXELS``, ``LENSPRINT_MAX_FILE_BYTES``,
        ``LENSPRINT_TASK_TIME_LIMIT`` and ``LENSPRINT_TASK_MEMORY_MB``."""
        return cls(
            max_pixels=_int_env("LENSPRINT_MAX_PIXELS", cls.max_pixels),
            max_file_bytes=_int_env("LENSPRINT_MAX_FILE_BYTES", cls.max_file_bytes),
            time_limit_s=_int_env("LENSPRINT_TASK_TIME_LIMIT", cls.time_limit_s),
            memory_limit_mb=_int_env("LENSPRINT_TASK_MEMORY_MB", cls.memory_limit_mb),
        )


@dataclass(frozen=True)
class RedeliverySettings:
    """How fast work held by a lost worker goes back to the queue.

    Attributes
    ----------
    visibility_timeout_s : int
        Redis redelivers a task not acknowledged within this time
        (``LENSPRINT_VISIBILITY_TIMEOUT``): keep it above the longest analysis.
    stale_after_s : int
        A job running this long on a worker of another machine is considered lost
        and requeued by the reaper (``LENSPRINT_STALE_AFTER``; default twice the hard
        task time limit). Workers on this machine are recognised dead by host:pid at once.
    reap_interval_s : float
        How often a waiting ``lensprint ingest`` looks for lost jobs
        (``LENSPRINT_REAP_INTERVAL``). When nothing has moved for ``stale_after_s``
        and nothing runs, it also sends the queued jobs again (a broker that lost
        its messages, e.g. Redis restarted without persistence).
    """

    visibility_timeout_s: int = 600
    stale_after_s: int = 270
    reap_interval_s: int = 30

    @classmethod
    def from_env(cls) -> RedeliverySettings:
        """Read the settings above from the environment."""
        limits = WorkerLimits.from_env()
        return cls(
            visibility_timeout_s=_int_env("LENSPRINT_VISIBILITY_TIMEOUT",
                                          cls.visibility_timeout_s),
            stale_after_s=_int_env("LENSPRINT_STALE_AFTER", 2 * (limits.time_limit_s + 15)),
            reap_interval_s=_int_env("LENSPRINT_REAP_INTERVAL", cls.reap_interval_s),
        )


def broker_url_from_env() -> str | None:
    """Return ``LENSPRINT_BROKER_URL``; None means the embedded default (local processes)."""
    return os.environ.get(BROKER_URL_ENV) or None


def fingerprint_cache_bytes_from_env(default_mb: int = 512) -> int:
    """Bytes of prepared fingerprint spectra one worker process keeps between photos
    (``LENSPRINT_FINGERPRINT_CACHE_MB``; 0 keeps none: each photo prepares its own)."""
    megabytes = _int_env(FINGERPRINT_CACHE_ENV, default_mb)
    if megabytes < 0:
        raise ValueError(f"{FINGERPRINT_CACHE_ENV} must be 0 or more, got {megabytes}")
    return megabytes << 20
