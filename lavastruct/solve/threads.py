"""Row launches split over CPU threads (the kernel side and its rules: ``lavastruct/sph/rows.py``).

Warp runs a CPU launch on one thread, and the CPU a user has (CI's included) has two cores or more. A
``RowLauncher`` with ``parts`` > 1 issues a row kernel as ``parts`` launches at once, part 0 from the calling
thread and the others from worker threads: Warp's CPU entry point is called through ctypes, which releases
the GIL, so the parts run in parallel. Results are bit-identical to one part (sph/rows.py). On CUDA, or with
one part, a row launch is one ``wp.launch`` of n threads, as before (and can be captured in a CUDA graph).

A kernel that folds into a shared array with an atomic (a minimum, a count) would race on the CPU, where
Warp's atomics are plain read-modify-writes; such an argument is passed as ``Private(array, op)``: part 0
writes the array itself, every other part a scratch copy of its own, folded into the array after the
launch (min or sum; the scratch is reset to the identity). Scratch copies are allocated at their first use,
so not inside a captured region (there are none on the CPU).

Thread count: ``solver.cpu_threads`` (0 = auto: the ``LAVASTRUCT_CPU_THREADS`` environment variable if set,
else the usable cores, at most 8, rounded down to a power of two). Parts must divide 64 (sph/rows.py).
"""

from __future__ import annotations

import collections
import ctypes
import os
import queue
import threading

import warp as wp

from ..sph.rows import SLOTS, make_rows, part_dim

MAX_THREADS = 8
#: recorded launches kept per launcher (a step records about 20; a caller passing new arrays evicts the oldest)
CACHE = 256
#: rows below which a launch stays whole: each part costs Warp's per-launch host work (~20-40 us on the CPU,
#: under the GIL) and a hand-off to a worker, more than the split saves for a short launch. A neighbour pass
#: costs ~0.1-0.3 us a row (split from 512 rows), a vector update of the Krylov loop ~10 ns (split from 4096
#: rows: dam_break_viscous, 12k rows, 2 threads, 181 ms a step against 185-210 ms with those left whole)
MIN_ROWS_PAIRS = 512
MIN_ROWS_VECTOR = 4096
BIG = 1.0e30


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask where the OS has one)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def resolve_threads(requested: int) -> int:
    """Parts of a CPU row launch for ``solver.cpu_threads`` = requested (0 = auto)."""
    if requested > 0:
        return int(requested)
    env = os.environ.get("LAVASTRUCT_CPU_THREADS")
    n = int(env) if env else usable_cores()
    n = max(1, min(n, MAX_THREADS))
    return 1 << (n.bit_length() - 1)


@wp.kernel
def fold_min(dst: wp.array(dtype=float), src: wp.array(dtype=float)):
    k = wp.tid()
    dst[k] = wp.min(dst[k], src[k])
    src[k] = BIG


@wp.kernel
def fold_sum_int(dst: wp.array(dtype=wp.int32), src: wp.array(dtype=wp.int32)):
    k = wp.tid()
    dst[k] = dst[k] + src[k]
    src[k] = 0


def host_count(array) -> int | None:
    """array[0] (int32) read on the host where that is free, on the CPU: a CPU "device" array is host memory and
    every CPU launch has returned before the next one starts, so this is no synchronisation (ctypes read, not
    the counted host transfer of ``numpy()``). None on CUDA, where it would be one: the kernel then bounds its
    rows on the device."""
    if array.device.is_cuda:
        return None
    return int(ctypes.c_int32.from_address(array.ptr).value)


class Private:
    """An argument a row kernel folds into with an atomic (op "min": float32 minima; "sum": int32 counts)."""

    __slots__ = ("array", "op")

    def __init__(self, array, op: str):
        assert op in ("min", "sum")
        self.array, self.op = array, op

    @property
    def identity(self):
        """What a part's scratch copy starts from and is reset to."""
        return BIG if self.op == "min" else 0

    @property
    def fold(self):
        """The kernel that folds a scratch copy into the array and resets it."""
        return fold_min if self.op == "min" else fold_sum_int


class _Worker:
    """A thread that runs the launches handed to it, one at a time, and reports each one's end."""

    def __init__(self):
        self.jobs: queue.SimpleQueue = queue.SimpleQueue()
        self.done: queue.SimpleQueue = queue.SimpleQueue()
        threading.Thread(target=self._run, daemon=True, name="lavastruct-rows").start()

    def _run(self):
        while True:
            job = self.jobs.get()
            try:
                job()
                self.done.put(None)
            except BaseException as e:  # handed back to the launching thread
                self.done.put(e)


_local = threading.local()


def _forget_workers():
    """In a forked child the worker threads are gone (only the forking thread survives): start afresh."""
    global _local
    _local = threading.local()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_workers)


def _workers(k: int) -> tuple:
    """k worker threads for the launches of the calling thread, shared by all its launchers (they launch one
    after the other; a launcher used from two threads at once, as by runs in threads of one process, would mix
    up the workers' reports, so each launching thread has its own)."""
    pool = getattr(_local, "pool", None)
    if pool is None:
        pool = _local.pool = []
    while len(pool) < k:
        pool.append(_Worker())
    return tuple(pool[:k])


class RowLauncher:
    """Launches row kernels (last argument a ``sph.rows.Rows``) over n rows, in ``parts`` parts on the CPU."""

    def __init__(self, device, threads: int = 1):
        self.device = wp.get_device(device)
        self.parts = 1 if self.device.is_cuda else int(threads)
        if SLOTS % self.parts:
            raise ValueError(f"cpu threads must divide {SLOTS}, got {self.parts}")
        self._rows: dict = {}
        self._scratch: dict = {}
        #: recorded launches of the parts, by kernel, rows and arguments (_key), the CACHE most recently used:
        #: a re-issued ``Launch`` costs ~8 us of host work under the GIL, a wp.launch of an 18-argument kernel
        #: ~45 us (measured), and two parts pay it one after the other
        self._cmds: collections.OrderedDict = collections.OrderedDict()

    def rows(self, n: int, part: int = 0, parts: int = 1):
        key = (n, part, parts)
        r = self._rows.get(key)
        if r is None:
            r = self._rows[key] = make_rows(n, part, parts)
        return r

    def _scratch_for(self, p: Private, part: int):
        key = (id(p.array), part)
        s = self._scratch.get(key)
        if s is None:
            # keyed by id: the array is kept in the entry, so its id is not reused while the entry lives
            s = self._scratch[key] = (wp.full(p.array.shape, p.identity, dtype=p.array.dtype, device=self.device),
                                      p.array)
        return s[0]

    def _args(self, args, part: int):
        out = []
        for a in args:
            if isinstance(a, Private):
                a = a.array if part == 0 else self._scratch_for(a, part)
            out.append(a)
        return out

    @staticmethod
    def _key(a):
        """What a recorded launch depends on of argument a: an array's identity and data pointer (and for a
        Private one its fold), a struct's packed bytes (its arrays' pointers and its values), a float's bits, an
        int's or bool's type and value. None for anything else (a vector, a list): that launch is not recorded."""
        if isinstance(a, Private):
            return ("private", a.op, id(a.array), a.array.ptr)
        if isinstance(a, wp.array):
            return (id(a), a.ptr)
        ct = getattr(a, "_ctype", None)
        if ct is not None:
            return (id(a), bytes(ct))
        if isinstance(a, float):
            return (float, a.hex())  # -0.0 is not 0.0
        if isinstance(a, (bool, int)):
            return (type(a), a)
        return None

    def launch(self, kernel, n: int, inputs, outputs=(), vector: bool = False):
        """kernel over rows [0, n): ``inputs`` and ``outputs`` as for wp.launch, the Rows argument appended; one
        launch below MIN_ROWS_PAIRS rows (MIN_ROWS_VECTOR for a ``vector`` kernel, one without a neighbour loop)."""
        if self.parts == 1 or n < (MIN_ROWS_VECTOR if vector else MIN_ROWS_PAIRS):
            wp.launch(kernel, dim=n, device=self.device, inputs=self._args(inputs, 0),
                      outputs=self._args(outputs, 0) + [self.rows(n)])
            return
        args = list(inputs) + list(outputs)
        keys = tuple(self._key(a) for a in args)
        key = (kernel, n, keys) if None not in keys else None
        entry = self._cmds.get(key) if key is not None else None
        if entry is None:  # recorded here, in this thread (which also loads the kernel's module)
            dim = part_dim(n, self.parts)
            cmds = [wp.launch(kernel, dim=dim, device=self.device, inputs=self._args(inputs, w),
                              outputs=self._args(outputs, w) + [self.rows(n, w, self.parts)], record_cmd=True)
                    for w in range(self.parts)]
            if key is not None:
                # the arguments are kept with the commands, so that their ids are not reused while recorded
                entry = self._cmds[key] = (cmds, (list(inputs), list(outputs)))
                if len(self._cmds) > CACHE:
                    self._cmds.popitem(last=False)
        else:
            self._cmds.move_to_end(key)
            cmds = entry[0]
        workers = _workers(self.parts - 1)
        for w, worker in enumerate(workers, start=1):
            worker.jobs.put(cmds[w].launch)
        error = None
        try:
            cmds[0].launch()
        except BaseException as e:
            error = e
        for worker in workers:
            # every worker's report is taken, even past an interrupt, or the next launch would take this one's
            # and return before its parts had run
            while True:
                try:
                    e = worker.done.get()
                    break
                except BaseException as interrupt:
                    error = error or interrupt
            error = error or e
        privates = [a for a in args if isinstance(a, Private)]
        if error is not None:
            for a in privates:  # a failed launch leaves nothing to fold into the next one
                for w in range(1, self.parts):
                    self._scratch_for(a, w).fill_(a.identity)
            raise error
        for a in privates:
            for w in range(1, self.parts):
                wp.launch(a.fold, dim=a.array.shape[0], device=self.device, inputs=[a.array, self._scratch_for(a, w)])
