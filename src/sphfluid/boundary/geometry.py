"""Solid geometry as plain arrays, in 2D and 3D alike.

* The domain is the axis-aligned box [lower, upper]; the fluid stays inside it.
* Convex obstacles (2D boxes and convex polygons, 3D boxes and half-space planes) are
  stored as intersections of half-spaces: a point x is inside the solid when
  n_f . x - d_f < 0 for every face f, with n_f the unit outward normal.
  ``planes[k] = (n_0, .., n_dim-1, d)``, polytope q owns rows ``poly_start[q]:poly_start[q+1]``.
* Spheres (circles in 2D): ``spheres[k] = (c_0, .., c_dim-1, radius)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Geometry:
    lower: np.ndarray
    upper: np.ndarray
    planes: np.ndarray = field(default=None)  # (m, dim + 1)
    poly_start: np.ndarray = field(default=None)  # (q + 1,)
    spheres: np.ndarray = field(default=None)  # (s, dim + 1)

    def __post_init__(self):
        self.lower = np.asarray(self.lower, dtype=np.float64)
        self.upper = np.asarray(self.upper, dtype=np.float64)
        dim = self.dim
        if self.planes is None:
            self.planes = np.zeros((0, dim + 1))
        if self.poly_start is None:
            self.poly_start = np.zeros(1, dtype=np.int64)
        if self.spheres is None:
            self.spheres = np.zeros((0, dim + 1))

    @property
    def dim(self) -> int:
        return self.lower.shape[0]

    @property
    def n_polytopes(self) -> int:
        return self.poly_start.shape[0] - 1

    def add_halfspaces(self, normals: np.ndarray, offsets: np.ndarray) -> None:
        """Add one convex solid {x : normals @ x < offsets}; normals are made unit length."""
        normals = np.asarray(normals, dtype=np.float64).reshape(-1, self.dim)
        offsets = np.asarray(offsets, dtype=np.float64).reshape(-1)
        length = np.linalg.norm(normals, axis=1)
        if np.any(length == 0):
            raise ValueError("a face normal has zero length")
        rows = np.column_stack([normals / length[:, None], offsets / length])
        self.planes = np.vstack([self.planes, rows])
        self.poly_start = np.append(self.poly_start, self.planes.shape[0]).astype(np.int64)

    def add_box(self, lower, upper) -> None:
        lower = np.asarray(lower, dtype=np.float64)
        upper = np.asarray(upper, dtype=np.float64)
        eye = np.eye(self.dim)
        self.add_halfspaces(np.vstack([eye, -eye]), np.concatenate([upper, -lower]))

    def add_polygon(self, vertices) -> None:
        """A convex polygon (2D), vertices in either winding order."""
        v = np.asarray(vertices, dtype=np.float64)
        area2 = np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
        if area2 < 0:
            v = v[::-1]
        edges = np.roll(v, -1, axis=0) - v
        normals = np.column_stack([edges[:, 1], -edges[:, 0]])  # outward for counter-clockwise
        offsets = np.einsum("ij,ij->i", normals, v)
        self.add_halfspaces(normals, offsets)

    def add_plane(self, point, normal) -> None:
        """A solid half-space; normal points out of the solid, into the fluid."""
        normal = np.asarray(normal, dtype=np.float64)
        self.add_halfspaces(normal[None, :], np.array([normal @ np.asarray(point, dtype=np.float64)]))

    def add_sphere(self, center, radius: float) -> None:
        self.spheres = np.vstack([self.spheres, np.append(np.asarray(center, dtype=np.float64), radius)])

    def signed_distance(self, x: np.ndarray) -> np.ndarray:
        """Distance from each point to the nearest solid (walls included); < 0 means inside a solid.

        Exact for spheres and walls; for polytopes the max over faces, exact inside and
        a lower bound outside. Used by tests and by scene sampling, not in the hot loop.
        """
        x = np.asarray(x, dtype=np.float64)
        walls = np.minimum((x - self.lower).min(axis=1), (self.upper - x).min(axis=1))
        return np.minimum(walls, self.obstacle_distance(x))

    def obstacle_distance(self, x: np.ndarray) -> np.ndarray:
        """:meth:`signed_distance` to the obstacles alone (inf where there are none)."""
        x = np.asarray(x, dtype=np.float64)
        dist = np.full(x.shape[0], np.inf)
        for q in range(self.n_polytopes):
            rows = self.planes[self.poly_start[q]: self.poly_start[q + 1]]
            dist = np.minimum(dist, (x @ rows[:, :-1].T - rows[:, -1]).max(axis=1))
        for s in self.spheres:
            dist = np.minimum(dist, np.linalg.norm(x - s[:-1], axis=1) - s[-1])
        return dist

    def inside_obstacle(self, x: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """True for points more than tol inside an obstacle (walls not counted)."""
        x = np.asarray(x, dtype=np.float64)
        inside = np.zeros(x.shape[0], dtype=bool)
        for q in range(self.n_polytopes):
            rows = self.planes[self.poly_start[q]: self.poly_start[q + 1]]
            inside |= (x @ rows[:, :-1].T - rows[:, -1]).max(axis=1) < -tol
        for s in self.spheres:
            inside |= np.linalg.norm(x - s[:-1], axis=1) - s[-1] < -tol
        return inside

    def outside_domain(self, x: np.ndarray, tol: float = 0.0) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        return np.any((x < self.lower - tol) | (x > self.upper + tol), axis=1)
