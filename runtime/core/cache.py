"""The build cache shared by every tool that compiles: content-hashed, atomically published."""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path


def cache_dir() -> Path:
    """Root of the build cache: ``$SBTWR_CACHE`` or ``~/.cache/sbtwr`` (created)."""
    root = os.environ.get("SBTWR_CACHE")
    path = Path(root) if root else Path.home() / ".cache" / "sbtwr"
    path.mkdir(parents=True, exist_ok=True)
    return path


def sha256(*parts: bytes | str) -> str:
    """Hash of the parts, each length-prefixed so the concatenation is unambiguous."""
    h = hashlib.sha256()
    for part in parts:
        data = part.encode() if isinstance(part, str) else part
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


def publish(tmp: Path, final: Path) -> Path:
    """Atomically move a freshly built cache entry into place (losing a race is fine)."""
    final.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.rename(tmp, final)
    except OSError:
        if not final.is_dir():
            raise
        shutil.rmtree(tmp, ignore_errors=True)  # another process published the same key
    return final


def new_tmp_dir() -> Path:
    """A fresh directory inside the cache (same filesystem, so ``publish`` can rename)."""
    base = cache_dir() / "tmp"
    base.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(dir=base))
