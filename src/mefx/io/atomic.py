"""Files that are either the old one or the whole new one, never half written.

Each writer writes a temporary in the target's own folder (same file system, so the rename
is atomic), hidden and named for the writing process and thread
(``.<name>.<pid>.<thread>.tmp``), then :func:`os.replace` s it onto the target. A writer
that raises removes its temporary and leaves the old file as it was; of concurrent writers
of one file, the last rename wins and the file is one of theirs, whole.

The new file is created as :func:`open` creates one (mode ``0o666`` less the umask), as
``Path.write_text`` would: the permissions are those of a freshly written file.
"""

from __future__ import annotations

import json
import os
import shutil
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Iterator

__all__ = ["writing", "write_text", "write_bytes", "write_json", "replace_folder"]


def temporary(path: Path) -> Path:
    """The temporary beside ``path`` this process and thread write before the rename."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")


@contextmanager
def writing(path: str | os.PathLike, mode: str = "wb", *, fsync: bool = False,
            **open_kwargs) -> Iterator[IO]:
    """A file object on the temporary, renamed onto ``path`` when the block ends without
    an exception (for writers that want a file: ``np.savez(f, ...)``, ``fig.savefig(f,
    format="png")``). ``fsync``: the data reach the disk before the rename."""
    if not mode.startswith("w"):
        raise ValueError(f"mode must be a write mode ('w', 'wb', ...), got {mode!r}")
    path = Path(path)
    tmp = temporary(path)
    try:
        with open(tmp, mode, **open_kwargs) as f:
            yield f
            if fsync:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | os.PathLike, text: str, *, encoding: str | None = None,
               fsync: bool = False) -> Path:
    """``Path(path).write_text(text)``, atomically; returns the path."""
    with writing(path, "w", encoding=encoding, fsync=fsync) as f:
        f.write(text)
    return Path(path)


def write_bytes(path: str | os.PathLike, data: bytes, *, fsync: bool = False) -> Path:
    """``Path(path).write_bytes(data)``, atomically; returns the path."""
    with writing(path, "wb", fsync=fsync) as f:
        f.write(data)
    return Path(path)


def write_json(path: str | os.PathLike, data, *, end: str = "\n", fsync: bool = False,
               **json_kwargs) -> Path:
    """``json.dumps(data, **json_kwargs) + end`` written atomically (serialised first, so
    data that cannot be serialised leave no file at all); returns the path."""
    return write_text(path, json.dumps(data, **json_kwargs) + end, fsync=fsync)


@contextmanager
def replace_folder(path: str | os.PathLike) -> Iterator[Path]:
    """An empty temporary folder beside ``path``, renamed to ``path`` when the block ends
    without an exception, removed (with what was written into it) when it raises.

    ``path`` must not exist or be an empty folder: :func:`os.replace` does not swap a
    folder that holds files (it raises, and the temporary is removed)."""
    path = Path(path)
    tmp = temporary(path)
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
