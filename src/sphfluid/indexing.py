"""Index conventions of the hot Numba loops.

Numba wraps a negative *signed* index around (``a[i]`` with ``i < 0`` reads ``a[n + i]``),
which costs a compare and a select on every access and keeps LLVM from simplifying the
address arithmetic of a gather such as ``v[pidx[p], 0]``. An unsigned index cannot be
negative, so the wrap-around code is not generated. The pair loops therefore

* index with :data:`U` (``np.uint64``): ``for p in range(U(a), U(b))``, ``j = U(pidx[p])``;
* read 2D arrays through flat views (``a.reshape(a.size)``, C-contiguous arrays only) at
  ``U(dim) * j + U(c)``: a 2D index tuple mixing unsigned and signed integers is converted
  back to signed;
* take the dimension as a compile-time constant, the number of axes of a tag array
  (:data:`DIM_TAGS`, as ``NeighborGrid.dim_tag``), so that ``U(dim) * j`` is a shift-add.

Measured: DFSPH's sweeps in about 0.55-0.65 of the time, the neighbour lists in 0.8 (the
decisions table of docs/developer/performance.md).

Keep index arithmetic all-unsigned: Numba types ``uint64 op int64`` as float64.

A ``reshape`` inside a kernel costs ~0.05 s of compile time on a cold cache (its error paths
are compiled with it): the kernels of the main job (muller2003: the force pass and the
fused searches, through ``NeighborGrid.update_with``) therefore get their flat views as
arguments, made by the Python caller (``a.reshape(-1)``, a view of a C-contiguous array).
The pressure solvers' kernels reshape inside (their first step compiles ~0.6 s longer).

Arrays and inlined helpers: Numba binds an ``inline="always"`` helper's array arguments to new
references, and where its reference-count pruning does not remove them, every call inside a
particle or candidate loop pays an ``NRT_incref``/``NRT_decref`` pair per array, atomic
operations on counters the threads share. Measured (docs/developer/performance.md): the
boundary search as a helper with loops and early exits cost over thirty times the same loop
written out, and the candidate compaction as a four-line helper taking the positions and the
candidate scratch doubled the boundary pass. Simple helpers over scalars (the kernels) cost nothing, and some
with arrays were measured free (``pair_divergence``, ``gather_neighbours``, ``cell_offsets``):
time a helper that takes arrays against the loop written out before keeping it in a hot loop.
"""

from __future__ import annotations

import numpy as np

#: the index type of the hot pair loops (module docstring)
U = np.uint64

#: the ``dim_tag`` of each dimension: an array whose number of axes is the dimension
DIM_TAGS = {2: np.zeros((1, 1)), 3: np.zeros((1, 1, 1))}
