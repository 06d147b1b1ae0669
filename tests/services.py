"""Real Redis and PostgreSQL servers for the tests, installed and started on demand.

A fresh machine may have neither: as root, missing servers are installed from
Debian's packages (SERVICES.md: redis-server ~7 s; postgresql). Each server runs
on a free loopback port in a throwaway folder and is stopped at the end.
"""

from __future__ import annotations

import glob
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

_APT_UPDATED = False


def _apt_install(*packages: str) -> None:
    global _APT_UPDATED
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        raise RuntimeError(f"cannot install {packages}: not root or no apt-get")
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    if not _APT_UPDATED:
        subprocess.run(["apt-get", "update", "-q"], check=True, env=env,
                       stdout=subprocess.DEVNULL)
        _APT_UPDATED = True
    subprocess.run(["apt-get", "install", "-y", "-q", "--no-install-recommends", *packages],
                   check=True, env=env, stdout=subprocess.DEVNULL)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _wait_for_port(port: int, timeout_s: float = 30) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with socket.socket() as sock:
            if sock.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise RuntimeError(f"no server came up on port {port}")


@dataclass
class RedisServer:
    """A throwaway redis-server on loopback."""

    port: int
    folder: Path

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    @classmethod
    def start(cls, port: int | None = None) -> RedisServer:
        if shutil.which("redis-server") is None:
            _apt_install("redis-server")
        folder = Path(tempfile.mkdtemp(prefix="lensprint-redis-"))
        port = port or free_port()
        subprocess.run(["redis-server", "--port", str(port), "--bind", "127.0.0.1",
                        "--daemonize", "yes", "--save", "", "--appendonly", "no",
                        "--dir", str(folder), "--pidfile", str(folder / "redis.pid"),
                        "--logfile", str(folder / "redis.log")], check=True)
        _wait_for_port(port)
        return cls(port, folder)

    def stop(self) -> None:
        subprocess.run(["redis-cli", "-p", str(self.port), "shutdown", "nosave"],
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
        # A test that set a password makes the unauthenticated shutdown fail
        # (NOAUTH), which left one daemon behind per run: end it by its pid too.
        try:
            pid = int((self.folder / "redis.pid").read_text())
            os.kill(pid, signal.SIGTERM)
        except (OSError, ValueError):
            pass  # already gone, or never wrote its pid
        shutil.rmtree(self.folder, ignore_errors=True)


def _postgres_bin() -> Path:
    for candidate in [shutil.which("initdb"),
                      *sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), reverse=True)]:
        if candidate:
            return Path(candidate).parent
    _apt_install("postgresql")
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), reverse=True)
    if not found:
        raise RuntimeError("postgresql installed but initdb not found")
    return Path(found[0]).parent


@dataclass
class PostgresServer:
    """A throwaway PostgreSQL cluster (initdb refuses root: run as user postgres)."""

    port: int
    folder: Path
    bindir: Path

    def url(self, database: str = "postgres") -> str:
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/{database}"

    def _run(self, *args: str) -> None:
        command = list(args)
        if os.geteuid() == 0:
            command = ["runuser", "-u", "postgres", "--", *command]
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)

    @classmethod
    def start(cls) -> PostgresServer:
        bindir = _postgres_bin()
        folder = Path(tempfile.mkdtemp(prefix="lensprint-pg-"))
        if os.geteuid() == 0:
            subprocess.run(["id", "postgres"], check=True, stdout=subprocess.DEVNULL)
            shutil.chown(folder, "postgres", "postgres")
        port = free_port()
        server = cls(port, folder, bindir)
        server._run(str(bindir / "initdb"), "-D", str(folder / "data"), "-U", "postgres",
                    "-A", "trust", "-E", "UTF8", "--locale=C.UTF-8", "--no-sync")
        server._run(str(bindir / "pg_ctl"), "-D", str(folder / "data"), "-l",
                    str(folder / "pg.log"), "-w", "-o",
                    f"-p {port} -k {folder} -c listen_addresses=127.0.0.1 -c fsync=off "
                    "-c synchronous_commit=off -c full_page_writes=off", "start")
        _wait_for_port(port)
        return server

    def create_database(self, name: str) -> str:
        import psycopg

        with psycopg.connect(f"host=127.0.0.1 port={self.port} user=postgres dbname=postgres",
                             autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}"')
            conn.execute(f'CREATE DATABASE "{name}"')
        return self.url(name)

    def stop(self) -> None:
        self._run(str(self.bindir / "pg_ctl"), "-D", str(self.folder / "data"), "-m",
                  "immediate", "-w", "stop")
        shutil.rmtree(self.folder, ignore_errors=True)
