"""mefx.io.atomic: a target is the old file or the whole new one; a failed write leaves the
old file and no temporary; concurrent writers (threads, processes) leave one writer's whole
file; the new file has a freshly written file's permissions; no module writes its own
temporary-and-rename any more."""

import json
import os
import re
import subprocess
import sys
import threading

import numpy as np
import pytest

from conftest import ROOT
from mefx.io import atomic


class Boom(Exception):
    pass


def test_each_writer_leaves_what_path_write_would(tmp_path):
    data = {"a": [1, 2.5], "µ": "é"}
    atomic.write_text(tmp_path / "t.txt", "héllo\n")
    atomic.write_bytes(tmp_path / "b.bin", b"\x00\x01\xff")
    atomic.write_json(tmp_path / "j.json", data, indent=1)
    atomic.write_json(tmp_path / "k.json", data, end="")
    assert (tmp_path / "t.txt").read_text() == "héllo\n"
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01\xff"
    assert (tmp_path / "j.json").read_text() == json.dumps(data, indent=1) + "\n"
    assert (tmp_path / "k.json").read_text() == json.dumps(data)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.bin", "j.json", "k.json", "t.txt"]


def test_a_file_object_writer_such_as_savez_is_renamed_whole(tmp_path):
    target = tmp_path / "a.npz"
    with atomic.writing(target) as f:
        np.savez(f, x=np.arange(5.0))
    assert np.array_equal(np.load(target)["x"], np.arange(5.0))
    assert [p.name for p in tmp_path.iterdir()] == ["a.npz"]


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002], ids=oct)
def test_the_new_file_has_the_permissions_write_text_gives(tmp_path, umask):
    old = os.umask(umask)
    try:
        (tmp_path / "plain").write_text("x")
        atomic.write_text(tmp_path / "atomic", "x")
        (tmp_path / "existing").write_text("x")
        os.chmod(tmp_path / "existing", 0o600)
        atomic.write_text(tmp_path / "existing", "y")   # as the copies did: a new file
    finally:
        os.umask(old)
    want = (tmp_path / "plain").stat().st_mode
    assert want & 0o777 == 0o666 & ~umask
    assert (tmp_path / "atomic").stat().st_mode == want
    assert (tmp_path / "existing").stat().st_mode == want


def test_a_writer_that_raises_mid_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "results.json"
    target.write_text("old, whole")
    with pytest.raises(Boom):
        with atomic.writing(target, "w") as f:
            f.write("new, half")
            f.flush()
            assert atomic.temporary(target).read_text() == "new, half"   # written beside it
            raise Boom
    assert target.read_text() == "old, whole"
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]


def test_data_json_cannot_serialise_leave_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "summary.json"
    target.write_text("old")
    with pytest.raises(TypeError):
        atomic.write_json(target, {"x": object()})
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_a_rename_that_fails_removes_the_temporary(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "inside").write_text("x")      # a folder in the way: os.replace refuses
    with pytest.raises(OSError):
        atomic.write_text(tmp_path / "d", "text")
    assert [p.name for p in tmp_path.iterdir()] == ["d"]


def test_the_temporary_is_hidden_in_the_same_folder_and_unique_to_process_and_thread(tmp_path):
    names = {}

    def record():
        names[threading.get_ident()] = atomic.temporary(tmp_path / "f.json")

    threads = [threading.Thread(target=record) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    mine = atomic.temporary(tmp_path / "f.json")
    assert mine.parent == tmp_path and mine.name.startswith(".f.json.") and mine.suffix == ".tmp"
    assert str(os.getpid()) in mine.name
    assert len({mine, *names.values()}) == 1 + len(names)


def _whole(data: bytes, size: int) -> bool:
    """One writer's file: ``size`` copies of one byte."""
    return len(data) == size and data == data[:1] * size


SIZE = 1 << 20


def test_concurrent_threads_leave_one_whole_file_and_a_reader_never_sees_a_torn_one(tmp_path):
    target = tmp_path / "progress.bin"
    atomic.write_bytes(target, b"a" * SIZE)
    stop, seen = threading.Event(), []

    def writer(byte):
        for _ in range(15):
            atomic.write_bytes(target, byte * SIZE)

    def reader():
        while not stop.is_set():
            seen.append(_whole(target.read_bytes(), SIZE))

    r = threading.Thread(target=reader)
    r.start()
    writers = [threading.Thread(target=writer, args=(bytes([b]),)) for b in b"bcde"]
    for t in writers:
        t.start()
    for t in writers:
        t.join()
    stop.set()
    r.join()
    assert seen and all(seen)
    assert _whole(target.read_bytes(), SIZE) and target.read_bytes()[:1] in b"bcde"
    assert [p.name for p in tmp_path.iterdir()] == ["progress.bin"]


WRITER = """
import sys
from pathlib import Path
from mefx.io import atomic
byte = sys.argv[2].encode()
for _ in range(20):
    atomic.write_bytes(Path(sys.argv[1]), byte * {size}, fsync=True)
"""


def test_concurrent_processes_leave_one_whole_file(tmp_path):
    target = tmp_path / "result.json"
    target.write_bytes(b"a" * SIZE)
    procs = [subprocess.Popen([sys.executable, "-c", WRITER.format(size=SIZE), str(target), c],
                              cwd=ROOT) for c in "wxyz"]
    seen = []
    while any(p.poll() is None for p in procs):
        seen.append(_whole(target.read_bytes(), SIZE))
    assert [p.wait(timeout=60) for p in procs] == [0, 0, 0, 0]
    assert all(seen)
    assert _whole(target.read_bytes(), SIZE) and target.read_bytes()[:1] in b"wxyz"
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]


def test_replace_folder_renames_a_whole_folder_or_leaves_none(tmp_path):
    target = tmp_path / "step-000000010"
    with pytest.raises(Boom):
        with atomic.replace_folder(target) as tmp:
            (tmp / "fields.f64").write_bytes(b"\0" * 8)
            raise Boom
    assert list(tmp_path.iterdir()) == []
    with atomic.replace_folder(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".") and not target.exists()
        (tmp / "state.json").write_text("{}")
    assert [p.name for p in tmp_path.iterdir()] == [target.name]
    assert (target / "state.json").read_text() == "{}"


# a rename of a temporary written by hand, in any of the spellings the copies used
HAND_WRITTEN = re.compile(r"os\.replace\(|\.replace\(\w*(path|target|folder)\b|\.rename\(")
ALLOWED = {"src/mefx/io/atomic.py",
           "src/mefx/beat/loop.py"}        # the beat's checkpoint swap (not this module's)


def test_no_module_but_atomic_renames_a_temporary_of_its_own():
    found = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "src" / "mefx").rglob("*.py")
                   if HAND_WRITTEN.search(p.read_text()))
    assert [f for f in found if f not in ALLOWED] == []
