"""The rows of a launch split over CPU threads (host side: ``lavastruct/solve/threads.py``).

Warp's CPU backend runs a launch on one thread. A kernel whose last argument is a :class:`Rows` can be
launched as ``parts`` launches, one per thread, that together cover its ``n`` rows once: part ``w`` takes
the blocks of ``64 / parts`` consecutive rows whose index in turn is w (rows [0, 32) to part 0, [32, 64) to
part 1, [64, 96) to part 0, ... for two parts). Each row is still computed by one thread with the same
arithmetic, so the split changes no result, provided the kernel writes only its own rows. The reductions
of the Krylov loop (``viscous_implicit``: row i adds into slot i % 64 of 64) stay race-free and keep their
order of addition: every slot belongs to one part, and a part reaches its rows in increasing order.

On CUDA ``parts`` is 1 and a thread's row is its thread index (``row_of`` is the identity).
"""

from __future__ import annotations

import warp as wp

#: the slots of a Krylov reduction (viscous_implicit.N_SLOTS); a part count must divide it
SLOTS = 64


@wp.struct
class Rows:
    """n rows [-], split into ``parts`` parts of which this launch is ``part`` (0 <= part < parts)."""

    n: int
    part: int
    parts: int


@wp.func
def row_of(rows: Rows, t: int):
    """The row of thread t of this part, or -1 past the last row (a launch of parts > 1 rounds up to whole
    blocks: part_dim)."""
    if rows.parts == 1:
        return t
    b = SLOTS // rows.parts
    i = ((t // b) * rows.parts + rows.part) * b + t % b
    if i >= rows.n:
        return -1
    return i


def part_dim(n: int, parts: int) -> int:
    """Threads of one part's launch over n rows: n for one part, else whole blocks of 64 / parts rows."""
    if parts == 1:
        return n
    return -(-n // SLOTS) * (SLOTS // parts)


def row_blocks(n: int, cuda: bool) -> int:
    """Threads of a launch over n rows of a kernel that sums over blocks (viscous_implicit.block_accumulate): n
    rounded up to whole blocks of 256 on CUDA (Warp's default block size), n on the CPU (blocks of one thread)."""
    return -(-n // 256) * 256 if cuda else n


def make_rows(n: int, part: int, parts: int) -> Rows:
    r = Rows()
    r.n, r.part, r.parts = int(n), int(part), int(parts)
    return r
