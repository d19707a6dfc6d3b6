"""``sphfluid bench``: what the benchmarks measure, in two modules.

* :mod:`~sphfluid.bench.throughput`: ``sphfluid bench``: particle-steps/s of muller2003 on the
  dam break, linear cost, JIT compile times, the solvers side by side, all-pairs vs grid
  neighbour search (``--json FILE`` writes every figure);
* :mod:`~sphfluid.bench.solvers`: ``sphfluid bench --solvers NAME...``: particle-simulated-seconds
  per wall second of the boundary-particle solvers on a 3D dam break
  (also ``python -m sphfluid.bench.solvers``).

Importing this package loads neither; the command (:mod:`sphfluid.cli.bench`) imports the one it runs.
"""
