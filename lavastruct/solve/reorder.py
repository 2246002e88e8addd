"""The fluid's memory order kept in the Z-order of its cells during a run (``solver.resort_every``).

The build sorts the fluid block [0, n_fluid) and the boundary block by the Morton (Z-order; Morton 1966)
key of their particles' cells of width 2h (build/particles.py ``order_by_cells``), so that the neighbours of
a particle sit at nearby indices and a pair kernel's gathers read few cache lines (shared/notes/gpu-floor.md:
a random memory order made a force pass 2.6x slower at 100k particles and 7x at 2.8M). The boundary does not
move, but the fluid flows and its order drifts: the particles of one cell come to lie far apart in memory.
Every ``solver.resort_every`` steps, at the start of a chunk (between host syncs, never inside a step or a
CUDA graph), ``Reorder.apply`` sorts the fluid block again by the same key, on the device: a key kernel, a
stable radix sort (wp.utils.radix_sort_pairs, ties in the current order, so two runs of one scene sort alike)
and one gather per per-particle array. DualSPHysics re-sorts by cell every step (Dominguez et al. 2011,
Comput. Phys. Commun. 182:1848, sec. 3); GPUSPH every step as part of its neighbour search.

What is permuted: every one-dimensional array of N rows reachable from the run (the Model's per-particle
constants, both States, the Workspace, the solvers, the effects; found by ``particle_arrays``, which walks
lavastruct's own objects and not Newton's), in place, so that every pointer a recorded launch or a CUDA
graph holds stays valid, and the Model's host array ``region``. Rows >= n_fluid (the boundary and the body
particles) never move. Arrays of N rows that a step overwrites before reading (the neighbour list's counts,
the Krylov vectors) are permuted too: harmless, and no array whose rows are particles can be missed by a list
kept by hand. Arrays whose entries are particle indices (the neighbour list's rows, the operator's columns,
the wet wall rows) have other lengths and are rebuilt every stage or solve before they are read.

``ids`` int32 (N,) holds the build index of each row (the identity before the first sort): frames are written
in build order through it (io/hdf5.py RunWriter.write_frame), a checkpoint stores it with the step of the
last sort, and a restore permutes the fresh build into the checkpoint's order before it loads the arrays.
A sort is one host synchronisation (the Model's host region follows the permutation), at a chunk boundary
where the run loop reads the device anyway.

Results: the same particles with the same values; the pair sums then meet their terms in another order, so a
run with re-sorts differs from one without at float32 rounding (tests/test_reorder.py bounds the difference).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..build.particles import MORTON_BITS, cell_keys_host, cell_origin

@wp.func
def _spread3(v: wp.uint64):
    """The 21 low bits of v moved to every third bit (bit k -> bit 3k)."""
    x = v & wp.uint64(0x1FFFFF)
    x = (x | (x << wp.uint64(32))) & wp.uint64(0x1F00000000FFFF)
    x = (x | (x << wp.uint64(16))) & wp.uint64(0x1F0000FF0000FF)
    x = (x | (x << wp.uint64(8))) & wp.uint64(0x100F00F00F00F00F)
    x = (x | (x << wp.uint64(4))) & wp.uint64(0x10C30C30C30C30C3)
    x = (x | (x << wp.uint64(2))) & wp.uint64(0x1249249249249249)
    return x


@wp.func
def _cell(x: float, inv_cell: float, origin: int):
    c = int(wp.floor(x * inv_cell)) - origin
    return wp.uint64(wp.clamp(c, 0, (1 << MORTON_BITS) - 1))


@wp.kernel
def morton_cell_keys(x: wp.array(dtype=wp.vec3), inv_cell: float, origin: wp.vec3i, keys: wp.array(dtype=wp.uint64),
                     values: wp.array(dtype=wp.int32)):
    """keys[i] = Morton key of the cell floor(x_i / cell) - origin (x in bit 0, y in bit 1, z in bit 2 of each
    triple, clamped to 21 bits an axis), values[i] = i, for the fluid rows i < dim."""
    i = wp.tid()
    xi = x[i]
    kx = _spread3(_cell(xi[0], inv_cell, origin[0]))
    ky = _spread3(_cell(xi[1], inv_cell, origin[1]))
    kz = _spread3(_cell(xi[2], inv_cell, origin[2]))
    keys[i] = kx | (ky << wp.uint64(1)) | (kz << wp.uint64(2))
    values[i] = i


@wp.kernel
def gather_words(src: wp.array2d(dtype=wp.int32), perm: wp.array(dtype=wp.int32), dst: wp.array2d(dtype=wp.int32)):
    """dst[r, w] = src[perm[r], w]: row r of the new order is row perm[r] of the old, word by word (any dtype
    of a multiple of 4 bytes, viewed as int32 words)."""
    r, k = wp.tid()
    dst[r, k] = src[perm[r], k]


@wp.kernel
def copy_words(src: wp.array2d(dtype=wp.int32), dst: wp.array2d(dtype=wp.int32)):
    r, k = wp.tid()
    dst[r, k] = src[r, k]


def walk_arrays(obj, path: str, descend, seen: set | None = None, depth: int = 0, max_depth: int = 16):
    """Yield (path, array) for every wp.array reachable from ``obj`` through dicts, lists, tuples, Warp struct
    instances and the attributes of objects for which ``descend(obj)`` holds, each object visited once."""
    seen = set() if seen is None else seen
    if id(obj) in seen or depth > max_depth:
        return
    seen.add(id(obj))
    if isinstance(obj, wp.array):
        yield path, obj
        return
    if isinstance(obj, dict):
        items = ((f"{path}[{k!r}]", v) for k, v in obj.items())
    elif isinstance(obj, (list, tuple)):
        items = ((f"{path}[{k}]", v) for k, v in enumerate(obj))
    elif hasattr(obj, "_cls") and type(obj).__module__.startswith("warp"):
        # a Warp struct instance (sph/neighbours.py Neighbours: the list's count array)
        items = ((f"{path}.{k}", getattr(obj, k, None)) for k in getattr(obj._cls, "vars", {}))
    elif hasattr(obj, "__dict__") and descend(obj):
        items = ((f"{path}.{k}", v) for k, v in vars(obj).items())
    else:
        return
    for p, v in items:
        yield from walk_arrays(v, p, descend, seen, depth + 1, max_depth)


def _lavastruct_object(obj) -> bool:
    """Descend into lavastruct's own objects only: not Newton's (no particle rows), not the scene."""
    return type(obj).__module__.startswith("lavastruct")


def particle_arrays(roots: dict, n: int) -> dict[str, wp.array]:
    """Every 1-D wp.array of ``n`` rows reachable from ``roots`` (name -> object) through lavastruct's own
    objects, by its first path (an array reached twice, e.g. an extension held by two solvers, once)."""
    seen: set = set()
    out: dict = {}
    for name, obj in roots.items():
        for path, a in walk_arrays(obj, name, _lavastruct_object, seen):
            if a.ndim == 1 and a.shape[0] == n and n > 0 and a.ptr is not None:
                out.setdefault(a.ptr, (path, a))
    return {path: a for path, a in out.values()}


def to_build_order(a: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Rows of ``a`` put back in build order: row r of ``a`` is the particle the build put at row ids[r]."""
    out = np.empty_like(a)
    out[ids] = a
    return out


class Reorder:
    """Sorts the fluid rows of a run by the Morton key of their 2h cells (module docstring). ``roots``: the
    objects whose per-particle arrays follow the order (Stepper passes the model, the States, the Workspace,
    the solvers and the extensions). ``every``: steps between sorts (0: never, ids stay the identity)."""

    def __init__(self, model, roots: dict, every: int, x0: wp.array):
        self.model, self.roots, self.every = model, roots, int(every)
        self.device = model.device
        n, nf = model.n, model.n_fluid
        #: int32 (N,): the build index of each row
        self.ids = wp.array(np.arange(n, dtype=np.int32), dtype=wp.int32, device=self.device)
        #: host step count of the last sort (checkpointed)
        self.sorted_at = 0
        self.sorts = 0
        self.cell = 2.0 * model.h  # the hash grid's cell (solve/integrators.py _Base.cell) and the build's
        # the build's cell origin: the smallest cell of the particles it sorted (fluid and boundary, no body)
        self.origin = cell_origin(x0.numpy()[: model.body_start], self.cell)
        self._keys = self._values = None
        self._views: dict = {}   # pointer -> int32 view (N, words) of a per-particle array
        self._scratch = None     # int32 (n_fluid * words,) shared by the gathers, words the widest dtype's
        if self.every > 0 and nf > 1:
            # everything a sort needs, allocated now (model.device_bytes_per_particle counts it): the keys and
            # values of the radix sort (twice n_fluid, its contract) and the scratch of the widest array
            self._keys = wp.zeros(2 * nf, dtype=wp.uint64, device=self.device)
            self._values = wp.zeros(2 * nf, dtype=wp.int32, device=self.device)
            words = max(self._view(a).shape[1] for a in self._arrays().values())
            self._scratch_view(words)

    @property
    def enabled(self) -> bool:
        """Sorts happen (resort_every > 0, particle_order = cells, at least two fluid particles)."""
        return self._keys is not None

    def due(self, steps: int) -> bool:
        """A sort is due before the chunk that starts after ``steps`` steps of the run."""
        return self.enabled and steps - self.sorted_at >= self.every

    def sort(self, x: wp.array, steps: int):
        """Sort the fluid rows by the cell keys of positions ``x`` (the current State's) and permute every
        per-particle array; ``steps``: the run's step count now."""
        nf = self.model.n_fluid
        wp.launch(morton_cell_keys, dim=nf, device=self.device,
                  inputs=[x, float(np.float32(1.0 / self.cell)), wp.vec3i(*[int(c) for c in self.origin])],
                  outputs=[self._keys, self._values])
        wp.utils.radix_sort_pairs(self._keys, self._values, nf)
        self.permute(self._values)
        self.sorted_at = int(steps)
        self.sorts += 1

    def permute(self, perm: wp.array):
        """Row r of the fluid block becomes old row perm[r] (int32, at least n_fluid entries, a permutation of
        0 .. n_fluid - 1) in every per-particle array, ``ids`` and the Model's host ``region``."""
        m = self.model
        nf = m.n_fluid
        for a in self._arrays().values():
            view = self._view(a)
            words = view.shape[1]
            scratch = self._scratch_view(words)
            wp.launch(gather_words, dim=(nf, words), device=self.device, inputs=[view, perm], outputs=[scratch])
            wp.launch(copy_words, dim=(nf, words), device=self.device, inputs=[scratch], outputs=[view])
        p = perm.numpy()[:nf] if isinstance(perm, wp.array) else np.asarray(perm)[:nf]
        m.region[:nf] = np.asarray(m.region)[:nf][p]

    def _arrays(self) -> dict[str, wp.array]:
        """The per-particle arrays of the run now (walked at every sort: an array allocated after the start is
        not missed) and ids."""
        arrays = particle_arrays(self.roots, self.model.n)
        arrays["reorder.ids"] = self.ids
        return arrays

    def _scratch_view(self, words: int) -> wp.array:
        nf = self.model.n_fluid
        if self._scratch is None or self._scratch.shape[0] < nf * words:
            self._scratch = wp.zeros(nf * words, dtype=wp.int32, device=self.device)
        v = wp.array(ptr=self._scratch.ptr, dtype=wp.int32, shape=(nf, words), device=self.device)
        v._ref = self._scratch
        return v

    def _view(self, a: wp.array) -> wp.array:
        hit = self._views.get(a.ptr)
        if hit is not None and hit.shape[0] == a.shape[0] and hit._ref is a:
            return hit
        size = wp.types.type_size_in_bytes(a.dtype)
        if size % 4 or not a.is_contiguous:
            # met when the Reorder is built (it walks the run's arrays then), unless the array came later
            raise TypeError(f"solver.resort_every: cannot permute the per-particle array {a.dtype} (itemsize "
                            f"{size} B, contiguous {a.is_contiguous}); arrays of N rows need a multiple of 4 B")
        words = size // 4
        view = wp.array(ptr=a.ptr, dtype=wp.int32, shape=(a.shape[0], words), device=a.device)
        view._ref = a  # keep the owner alive as long as the view
        self._views[a.ptr] = view
        return view

    def in_build_order(self, a: np.ndarray) -> np.ndarray:
        """Rows of a host array of N rows in build order (a device read of ids once a sort happened)."""
        return a if self.sorts == 0 else to_build_order(a, self.host_ids()[: len(a)])

    def host_ids(self) -> np.ndarray:
        """ids on the host (a device read: at syncs only)."""
        return self.ids.numpy()

    def is_identity(self) -> bool:
        return self.sorts == 0 or bool(np.array_equal(self.host_ids(), np.arange(self.model.n)))


__all__ = ["Reorder", "particle_arrays", "walk_arrays", "to_build_order", "morton_cell_keys", "cell_keys_host",
           "MORTON_BITS"]
