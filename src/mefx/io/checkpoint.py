"""Checkpoint and restart: a killed run continues from its last checkpoint, on any number of
ranks, and ends with the same fields as a run that was never interrupted.

What is saved is what each part of the run says its state is: the simulation, its solvers
and every observer have ``checkpoint_state()`` (a dict) and ``restore_state(state)``. In
that dict a :class:`Nodal` (or a dolfinx ``Function``) is a field on a function space;
anything else is plain data (numbers, strings, lists, dicts, tuples, numpy arrays) that
rank 0 holds for the whole run (an observer whose data lives on another rank brings it
to rank 0 in ``checkpoint_state``, which every rank calls). To restore, the resumed
run's object gives its ``checkpoint_state()`` as a template: the fields it names are
filled in place (so a Nodal wraps the object's own array), the data is put back, and
``restore_state`` gets that dict on every rank.

Fields are stored partition-free: each owned degree of freedom is named by the mesh
entity it sits on, that entity given by the sorted *input* indices of its vertices
(``mesh.geometry.input_global_indices``: the order the mesh generator or file gave them,
which no partition changes; dolfinx's global dof numbering does change with the
partition), its dimension and the block component. Rank 0 gathers the values and writes
them sorted by that name, with a hash of the sorted names, so a checkpoint is laid out
the same whatever the number of ranks that wrote it; a run on another partition sorts its
own names the same way and scatters the values back (ghosts by a forward scatter). A
mixed space (the solid's Taylor–Hood state) is stored as its collapsed subspaces. A mesh
that is not the checkpoint's (another resolution, other cells) is refused.

(adios4dolfinx, which writes Functions with the input ordering the same way, needs the
Python bindings of an ADIOS2 built with MPI; the ``adios2`` wheel this project installs
is serial, so mefx does it itself, with numpy files written by rank 0.)

The folder ``checkpoint/`` holds ``step-<n>/`` (:func:`write_state`) and ``meta.json``
naming the one to resume from. Rank 0 writes a new step folder under a temporary name,
renames it into place, then replaces ``meta.json`` atomically, and only then removes
older step folders: a run killed at any moment leaves a meta.json naming a complete
checkpoint. A resume needs the same scenario (:func:`fingerprint`), not the same number
of ranks; a checkpoint of an older mefx (one pickle per rank) is refused.

After a checkpoint the solid's next solve refactors its Jacobian (in the uninterrupted run
as in the resumed one), so both take the same arithmetic path.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from pathlib import Path

import numpy as np

import dolfinx

from mefx.errors import CannotResume
from mefx.io import atomic

FOLDER = "checkpoint"
FORMAT = 2                      # 1 (no "format" in meta.json): one pickle per rank
INLINE = 64                     # numpy arrays up to this size go in state.json


def fingerprint(scenario_json: dict) -> str:
    """What must not change between a run and its resume (output settings may)."""
    relevant = {k: v for k, v in scenario_json.items() if k not in ("output", "time", "description")}
    relevant["dt"] = scenario_json.get("time", {}).get("dt")
    return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()[:16]


class Nodal:
    """A field in a checkpoint state: a local array of a function space's degrees of
    freedom (owned, then ghosts; blocks unrolled), stored partition-free. ``Nodal(f)``
    for a Function, ``Nodal(V, array)`` for an array laid out as one (an observer's
    per-node array on the P1 space). On restore the array is filled in place, ghosts
    included; ``np.asarray(nodal)`` is the array."""

    __slots__ = ("space", "array")

    def __init__(self, space, array: np.ndarray | None = None):
        if array is None:                         # a Function
            space, array = space.function_space, space.x.array
        self.space, self.array = space, array

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.array, dtype=dtype)


# -- partition-free names of degrees of freedom ---------------------------------------------

def dof_keys(V) -> np.ndarray:
    """Partition-free names of the owned dofs of a (non-mixed) space, one row per unrolled
    dof: (entity dimension, block component, the entity's vertex input indices sorted,
    padded with -1). Elements with more than one dof per entity and block are refused
    (their order within the entity would need the entity's orientation)."""
    mesh = V.mesh
    top, tdim = mesh.topology, mesh.topology.dim
    dm = V.dofmap
    bs, layout = dm.index_map_bs, dm.dof_layout
    cells = dm.list
    n_cells = len(cells)
    nv = dolfinx.cpp.mesh.cell_num_entities(top.cell_type, 0)
    imap0 = top.index_map(0)
    vertices = np.arange(imap0.size_local + imap0.num_ghosts, dtype=np.int32)
    top.create_connectivity(0, tdim)             # entities_to_geometry goes vertex -> cell
    nodes = dolfinx.mesh.entities_to_geometry(mesh, 0, vertices).reshape(-1)
    inputs = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)[nodes]
    n_blocks = dm.index_map.size_local + dm.index_map.num_ghosts
    keys = np.full((n_blocks, 1 + nv), -1, dtype=np.int64)
    for d in range(tdim + 1):
        n_ent = dolfinx.cpp.mesh.cell_num_entities(top.cell_type, d)
        local = [list(layout.entity_dofs(d, i)) for i in range(n_ent)]
        if not any(local):
            continue
        if any(len(ld) > 1 for ld in local):
            raise ValueError(f"checkpoint: {V.ufl_element()} has several dofs on one "
                             f"{d}-dimensional entity; not supported")
        if d == tdim:
            entities = np.arange(n_cells, dtype=np.int32)[:, None]
        else:
            top.create_connectivity(tdim, d)
            entities = top.connectivity(tdim, d).array.reshape(-1, n_ent)[:n_cells]
        if d == 0:
            ent_vertices = None
        else:
            top.create_connectivity(d, 0)
            e2v = top.connectivity(d, 0)
            ent_vertices = e2v.array.reshape(-1, int(e2v.offsets[1] - e2v.offsets[0]))
        for i, ld in enumerate(local):
            if not ld:
                continue
            e = entities[:, i]
            verts = e[:, None] if ent_vertices is None else ent_vertices[e]
            names = np.sort(inputs[verts], axis=1)
            dofs = cells[:, ld[0]]
            keys[dofs, 0] = d
            keys[dofs, 1:1 + names.shape[1]] = names
    owned = keys[: dm.index_map.size_local]
    if len(owned) and owned[:, 0].min() < 0:
        raise ValueError(f"checkpoint: a dof of {V.ufl_element()} is on no local cell")
    rows = np.repeat(owned, bs, axis=0)
    comp = np.tile(np.arange(bs, dtype=np.int64), len(owned))
    return np.column_stack([rows[:, :1], comp, rows[:, 1:]])


class _Space:
    """A function space as the checkpoint sees it: its parts (the space itself, or the
    collapsed subspaces of a mixed one), each with the local indices of its owned dofs
    and their names; on rank 0, after :meth:`canonical`, the order that sorts the gathered
    names and their hash."""

    def __init__(self, V):
        self.V = V
        self.element = str(V.ufl_element())
        imap = V.dofmap.index_map
        self.n_local = (imap.size_local + imap.num_ghosts) * V.dofmap.index_map_bs
        if V.ufl_element().is_mixed:
            subs = []
            for i in range(V.num_sub_spaces):
                Vi, dofs = V.sub(i).collapse()
                if Vi.ufl_element().is_mixed:
                    raise ValueError(f"checkpoint: nested mixed space {self.element}")
                subs.append((Vi, np.asarray(dofs[0] if isinstance(dofs, list) else dofs).reshape(-1)))
        else:
            subs = [(V, None)]
        self.parts = []
        for Vi, dofs in subs:
            keys = dof_keys(Vi)          # the owned dofs: a slice, or (a subspace) indices
            index = slice(0, len(keys)) if dofs is None else dofs[: len(keys)]
            self.parts.append((index, keys))
        self._canonical = None
        self._scatter = None

    def canonical(self, comm):
        """Per part: (sizes of each rank's owned part, the order that sorts the gathered
        names, hash of the sorted names, count) on rank 0; None elsewhere. Collective."""
        if self._canonical is None:
            out = []
            for _, keys in self.parts:
                gathered = comm.gather(keys, root=0)
                if comm.rank == 0:
                    k = np.concatenate(gathered)
                    order = np.lexsort(k.T[::-1])
                    s = np.ascontiguousarray(k[order])
                    if len(s) > 1 and not np.any(s[1:] != s[:-1], axis=1).all():
                        raise ValueError(f"checkpoint: two dofs of {self.element} share a name")
                    out.append(([len(g) for g in gathered], order,
                                hashlib.sha256(s.tobytes()).hexdigest(), len(s)))
            self._canonical = out if comm.rank == 0 else [None] * len(self.parts)
        return self._canonical

    def fill_ghosts(self, array: np.ndarray) -> None:
        if self._scatter is None:
            self._scatter = dolfinx.fem.Function(self.V)
        f = self._scatter
        f.x.array[:] = array
        f.x.scatter_forward()
        array[:] = f.x.array


def _space(cache: dict, V) -> _Space:
    entry = cache.get(id(V))
    if entry is None or entry.V is not V:
        entry = cache[id(V)] = _Space(V)
    return entry


# -- the state tree: fields apart, data as JSON (+ npz for larger arrays) -------------------

def _flatten(tree, path: str, fields: list, arrays: list):
    if isinstance(tree, dolfinx.fem.Function):
        tree = Nodal(tree)
    if isinstance(tree, Nodal):
        if len(tree.array) != local_dofs(tree.space):
            raise ValueError(f"checkpoint: {path} has {len(tree.array)} values, its space "
                             f"{local_dofs(tree.space)} local dofs")
        fields.append((path, tree))
        return {"__field__": path}
    if isinstance(tree, dict):
        out = {}
        for k, v in tree.items():
            if not isinstance(k, str) or "/" in k or k.startswith("__"):
                raise TypeError(f"checkpoint: {path} has key {k!r} (keys are strings, no '/', "
                                "not starting with '__')")
            out[k] = _flatten(v, f"{path}/{k}", fields, arrays)
        return out
    if isinstance(tree, (list, tuple)):
        items = [_flatten(v, f"{path}/{i}", fields, arrays) for i, v in enumerate(tree)]
        return items if isinstance(tree, list) else {"__tuple__": items}
    if isinstance(tree, np.ndarray):
        if tree.dtype.kind not in "biuf":
            raise TypeError(f"checkpoint: {path} is an array of {tree.dtype}")
        if tree.size <= INLINE:
            return {"__array__": tree.tolist(), "dtype": tree.dtype.str, "shape": list(tree.shape)}
        arrays.append(tree)
        return {"__npz__": f"d{len(arrays) - 1}"}
    if isinstance(tree, np.generic):
        return tree.item()
    if tree is None or isinstance(tree, (bool, int, float, str)):
        return tree
    raise TypeError(f"checkpoint: {path} holds a {type(tree).__name__}, which is neither a field "
                    "nor JSON/npz-able data")


def _unflatten(node, fields: dict, arrays):
    if isinstance(node, dict):
        if "__field__" in node:
            return fields[node["__field__"]]
        if "__tuple__" in node:
            return tuple(_unflatten(v, fields, arrays) for v in node["__tuple__"])
        if "__array__" in node:
            return np.array(node["__array__"], dtype=np.dtype(node["dtype"])).reshape(node["shape"])
        if "__npz__" in node:
            return arrays[node["__npz__"]]
        return {k: _unflatten(v, fields, arrays) for k, v in node.items()}
    if isinstance(node, list):
        return [_unflatten(v, fields, arrays) for v in node]
    return node


def local_dofs(V) -> int:
    """The length of a Function's local array on V (owned and ghost dofs, times the block
    size)."""
    imap = V.dofmap.index_map
    return (imap.size_local + imap.num_ghosts) * V.dofmap.index_map_bs


def _groups(fields) -> dict:
    """Fields by space, in the order of first appearance (the same on every rank)."""
    groups: dict[int, list] = {}
    for path, nodal in fields:
        groups.setdefault(id(nodal.space), []).append((path, nodal))
    return groups


def write_state(folder: Path, tree: dict, comm, cache: dict) -> None:
    """Write ``tree`` (a checkpoint state) to ``folder``, complete before it appears under
    that name: ``state.json`` (the data, and where each field's values are), ``fields.f64``
    (the values: for each space and part, a row per dof in the order of their names, a
    column per field; little-endian float64) and, when the data holds larger arrays,
    ``data.npz``. Collective; rank 0 writes."""
    fields, arrays = [], []
    skeleton = _flatten(tree, "", fields, arrays)
    values, manifest, offset = [], {"spaces": [], "fields": {}}, 0
    for k, items in enumerate(_groups(fields).values()):
        sp = _space(cache, items[0][1].space)
        canon = sp.canonical(comm)
        parts = []
        for (index, keys), c in zip(sp.parts, canon):
            block = np.empty((len(keys), len(items)))      # a row per owned dof
            for j, (_, nodal) in enumerate(items):
                block[:, j] = nodal.array[index]
            if comm.size == 1:
                gathered = block
            else:
                gathered = np.empty((c[3], len(items))) if comm.rank == 0 else None
                comm.Gatherv(block, None if gathered is None else
                             (gathered, [n * len(items) for n in c[0]]), root=0)
            if comm.rank == 0:                  # rows in the order of the sorted names
                values.append(np.take(gathered, c[1], axis=0))
                parts.append({"names_sha256": c[2], "count": c[3], "at": offset})
                offset += gathered.size
        for j, (path, _) in enumerate(items):
            manifest["fields"][path] = {"space": k, "column": j}
        manifest["spaces"].append({"element": sp.element, "columns": len(items), "parts": parts})
    if comm.rank == 0:
        with atomic.replace_folder(folder) as tmp:
            with open(tmp / "fields.f64", "wb") as f:
                for v in values:
                    f.write(np.ascontiguousarray(v, dtype="<f8").data)
            if arrays:
                np.savez(tmp / "data.npz", **{f"d{i}": a for i, a in enumerate(arrays)})
            (tmp / "state.json").write_text(json.dumps({"format": FORMAT, "manifest": manifest,
                                                        "state": skeleton}))
    comm.barrier()


class StateReader:
    """A written state, read on rank 0 (what every rank needs is broadcast): :meth:`fill`
    puts the part under a path into a template state (``checkpoint_state()`` of the run
    that resumes) and returns it for ``restore_state``. Collective."""

    def __init__(self, folder: Path, comm):
        self.comm, self.folder = comm, folder
        self._cache: dict = {}
        head, error = None, None
        if comm.rank == 0:
            try:
                doc = json.loads((folder / "state.json").read_text())
                self._values = np.fromfile(folder / "fields.f64", dtype="<f8")
                data = {}
                if (folder / "data.npz").exists():
                    with np.load(folder / "data.npz") as npz:
                        data = {k: npz[k] for k in npz.files}
                head = (doc["manifest"], doc["state"], data)
                size = sum(part["count"] * sp["columns"] for sp in doc["manifest"]["spaces"]
                           for part in sp["parts"])
                if len(self._values) != size:
                    raise ValueError(f"fields.f64 holds {len(self._values)} values, not {size}")
            except (OSError, ValueError, KeyError) as e:
                error = f"{folder}: the checkpoint cannot be read ({type(e).__name__}: {e})"
        error = comm.bcast(error, root=0)
        if error:
            raise CannotResume(error)
        self.manifest, self.state, self._data = comm.bcast(head, root=0)

    def _fail(self, message: str):
        raise CannotResume(f"{self.folder.parent.parent}: {message}")

    def fill(self, path: str, template) -> object:
        fields = []
        _flatten(template, path, fields, [])
        saved = self.state
        for key in path.strip("/").split("/") if path else ():
            saved = saved[int(key)] if isinstance(saved, list) else saved[key]
        wanted = {p for p, _ in fields}
        held = {p for p in self.manifest["fields"] if p == path or p.startswith(path + "/")}
        if wanted != held:
            extra, missing = sorted(held - wanted), sorted(wanted - held)
            self._fail("the checkpoint's state does not fit this run"
                       + (f": it has {', '.join(extra)}, which this run has not" if extra else "")
                       + (f"; it lacks {', '.join(missing)}" if missing else ""))
        for items in _groups(fields).values():
            self._fill_group(items)
        return _unflatten(saved, dict(fields), self._data)

    def _fill_group(self, items) -> None:
        comm = self.comm
        sp = _space(self._cache, items[0][1].space)
        where = [self.manifest["fields"][path] for path, _ in items]
        spaces = {w["space"] for w in where}
        stored = self.manifest["spaces"][where[0]["space"]]
        if len(spaces) != 1 or stored["element"] != sp.element or len(stored["parts"]) != len(sp.parts):
            self._fail(f"{items[0][0]} is on {stored['element']} in the checkpoint, on "
                       f"{sp.element} in this run")
        canon = sp.canonical(comm)
        for p, ((index, keys), c) in enumerate(zip(sp.parts, canon)):
            bad = None
            if comm.rank == 0:
                s = stored["parts"][p]
                if (s["count"], s["names_sha256"]) != (c[3], c[2]):
                    bad = (f"the mesh is not the checkpoint's ({items[0][0]}: {c[3]} dofs here, "
                           f"{s['count']} there, or other entities)")
            bad = comm.bcast(bad, root=0)
            if bad:
                self._fail(bad)
            full = None
            if comm.rank == 0:                              # a row per dof, gathered order
                order, s = c[1], stored["parts"][p]
                block = self._values[s["at"]: s["at"] + s["count"] * stored["columns"]]
                block = block.reshape(s["count"], stored["columns"])
                full = np.empty((len(order), len(items)))
                full[order] = block[:, [w["column"] for w in where]]
            mine = np.empty((len(keys), len(items)))
            comm.Scatterv(None if full is None else (full, [n * len(items) for n in c[0]]),
                          mine, root=0)
            for j, (_, nodal) in enumerate(items):
                nodal.array[index] = mine[:, j]
        for _, nodal in items:
            sp.fill_ghosts(nodal.array)


class ObserverStates:
    """The observers' part of a checkpoint, restored into the observers of the resumed run
    once they have started (``Simulation.run`` calls it with its observers). Collective."""

    def __init__(self, reader: StateReader):
        self.reader = reader
        self.kinds = [o["kind"] for o in reader.state["observers"]]

    def __call__(self, observers) -> None:
        stateful = [o for o in observers if hasattr(o, "checkpoint_state")]
        kinds = [type(o).__name__ for o in stateful]
        if kinds != self.kinds:
            raise ValueError(f"the observers differ from those of the checkpoint ({kinds} "
                             f"here, {self.kinds} there)")
        for k, obs in enumerate(stateful):
            obs.restore_state(self.reader.fill(f"/observers/{k}/state",
                                               obs.checkpoint_state()))


# -- the observer that writes them, and the resume ------------------------------------------

class Checkpointer:
    """Observer: a checkpoint every ``interval`` ms of simulated time (and at a stop asked
    for by a signal), holding the simulation's state and that of each observer that has
    ``checkpoint_state``."""

    category = "output"

    def __init__(self, folder: Path, interval: float, fingerprint: str, observers=()):
        self.folder, self.interval, self.fingerprint = Path(folder) / FOLDER, interval, fingerprint
        self.observers = [o for o in observers if hasattr(o, "checkpoint_state")]
        self.written = 0
        self.wall_before = 0.0       # set-up and earlier attempts' wall time, seconds
        self._spaces: dict = {}

    def start(self, sim):
        self._every = max(1, int(round(self.interval / sim.dt)))
        self._t0 = time.perf_counter()        # the folder is made by the first write

    def after_step(self, sim):
        if sim.n % self._every == 0 and sim.stopped is None:
            self.write(sim)

    def write(self, sim) -> None:
        comm = sim.comm
        tree = {"simulation": sim.checkpoint_state(),
                "observers": [{"kind": type(o).__name__, "state": o.checkpoint_state()}
                              for o in self.observers]}
        name = f"step-{sim.n:09d}"
        if comm.rank == 0:
            self.folder.mkdir(parents=True, exist_ok=True)
        if comm.rank == 0 and (self.folder / name).exists():   # never replace a named one
            name += f"-{time.time_ns()}"
        write_state(self.folder / name, tree, comm, self._spaces)
        if comm.rank == 0:
            meta_path = self.folder / "meta.json"
            atomic.write_json(meta_path, {"format": FORMAT, "state": name, "t_ms": sim.t,
                                          "n": sim.n, "ranks": comm.size,
                                          "fingerprint": self.fingerprint,
                                          "wall_s": self.wall_before + time.perf_counter()
                                          - self._t0})
            for old in self.folder.iterdir():      # earlier steps, and an older mefx's files
                if old.name != name and (old.name.startswith("step-") or old.suffix == ".pkl"):
                    shutil.rmtree(old) if old.is_dir() else old.unlink(missing_ok=True)
        comm.barrier()
        self.written += 1

    def finish(self, sim):
        if getattr(sim, "interrupted", 0) and sim.stopped is None and sim.n % self._every:
            self.write(sim)                 # a run stopped by a signal resumes from here
        return {"checkpoints": {"written": self.written, "interval_ms": self.interval}}


def read_meta(out: Path) -> dict | None:
    path = Path(out) / FOLDER / "meta.json"
    return json.loads(path.read_text()) if path.exists() else None


def restore(sim, out: Path, fingerprint: str) -> tuple[dict, ObserverStates]:
    """Put the checkpointed state into ``sim`` (on any number of ranks); returns (meta, the
    observers' states, to hand to ``sim.run(restore_states=...)``). Collective."""
    meta = read_meta(out)
    if meta is None:
        raise CannotResume(f"{out}: no complete checkpoint to resume from")
    if meta.get("format") != FORMAT:
        raise CannotResume(f"{out}: the checkpoint was written by an older mefx (one file per "
                           "rank, format 1) and cannot be resumed by this one; rerun with --force")
    if meta["fingerprint"] != fingerprint:
        raise CannotResume(f"{out}: the scenario changed since the checkpoint (only output "
                           "settings and the duration may change on resume)")
    folder = Path(out) / FOLDER / meta["state"]
    if not sim.comm.bcast((folder / "state.json").exists() if sim.comm.rank == 0 else None, root=0):
        raise CannotResume(f"{out}: meta.json names {meta['state']} but it is missing "
                           "(a damaged checkpoint)")
    reader = StateReader(folder, sim.comm)
    sim.restore_state(reader.fill("/simulation", sim.checkpoint_state()))
    return meta, ObserverStates(reader)
