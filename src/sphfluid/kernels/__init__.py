"""The smoothing kernels, both families, with their 2D and 3D normalisations.

mcg03.py: poly6, spiky and viscosity of Mueller, Charypar & Gross 2003 (the muller2003
solver; the 2D constants are derived in docs/kernels.md). spline.py: the cubic spline
(Monaghan 1992) and Wendland C2 of the pressure solvers, with the cohesion and adhesion
kernels of Akinci, Akinci & Teschner 2013. Both modules hold Numba scalar functions for the
hot loops and vectorised NumPy evaluations, the tested references for the formulas that
the hot loops write out. The lowest layer: imports nothing else of the package.
"""
