"""SPEC §2's evidence path of a file inside a container: ``<container>!/<partition>/<path>``."""

from __future__ import annotations

import os

SEPARATOR = "!/"


def inside(container_path: str, inner_path: str) -> str:
    """The evidence path of ``inner_path`` inside the container at ``container_path``."""
    return f"{container_path}{SEPARATOR}{inner_path}"


def split_host(path: str) -> tuple[str, str] | None:
    """(host container file, the rest) of a path into a container; None for a plain path.

    A plain file whose own name holds ``!/`` (a folder named ``x!``) stays plain:
    the host is the first prefix that is a regular file.
    """
    if SEPARATOR not in path or os.path.isfile(path):
        return None
    start = 0
    while (index := path.find(SEPARATOR, start)) != -1:
        if os.path.isfile(path[:index]):
            return path[:index], path[index + len(SEPARATOR):]
        start = index + 1
    return None
