"""Which arrays of a snapshot are worth compressing (the npz snapshots and the VTK files).

Why: at full scale a snapshot is ~21 MB of arrays, and deflating all of them cost 0.5 s (npz)
and 1.4 s (meshio's zlib VTK) of the writer thread per snapshot. With as many ranks as cores
that thread takes its time from the DEM (each rank waits for the slowest at every step), so
the writing showed as a doubled DEM time for ~7 intervals after each snapshot of a 2-rank
run (fourteenth session, README's performance table). Half of the arrays hardly compress (positions,
radii, friction and drag forces: 3-7 % at deflate level 1, ~55 ms each), the others a lot
(velocities of a mostly resting bed, ids, flags: 80-95 %, 5-15 ms each), and between them
the fields and the (x, y, 0) triples that VTK wants shrink to 60-70 % at 25-60 MB/s (60-140 ms
each). Deflating only what a sample says halves or better keeps most of the saving in size for
a small part of the time.
"""

from __future__ import annotations

import zlib

#: deflate level for the arrays that are compressed (level 1: the fastest; the larger levels
#: gain a few % on these arrays at 1.5-2x the time)
LEVEL = 1
#: compress when a sample shrinks below this fraction of its size
WORTH_RATIO = 0.5
_SAMPLE = 1 << 13        # bytes per sample
_SAMPLES = 8             # samples spread evenly over the buffer


def worth_compressing(data: bytes | memoryview) -> bool:
    """True if deflating ``data`` (at ``LEVEL``) is expected to shrink it below WORTH_RATIO
    of its size, judged from 8 samples of 8 KiB spread evenly over it (a field's cells
    outside the cell are constant and its bed is not: a sample or two would misjudge it);
    buffers of up to 64 KiB are judged whole."""
    view = memoryview(data).cast("B")
    n = view.nbytes
    if n == 0:
        return False
    if n <= _SAMPLES * _SAMPLE:
        parts = [view]
    else:
        step = (n - _SAMPLE) // (_SAMPLES - 1)
        parts = [view[k * step:k * step + _SAMPLE] for k in range(_SAMPLES)]
    raw = sum(p.nbytes for p in parts)
    packed = sum(len(zlib.compress(p, LEVEL)) for p in parts)
    return packed < WORTH_RATIO * raw
