"""Helpers shared by the sample-data converters: dense numpy -> OpenVDB grids, an
anisotropic linear transform, a read-back check and a camera for the scene files.

Run with Debian's interpreter (/usr/bin/python3): it needs python3-openvdb and
python3-numpy. The module name of Debian's OpenVDB binding is `pyopenvdb`.
"""

import math

import numpy as np
import pyopenvdb as vdb


def linear_transform(spacing, origin):
    """A linear transform whose index point (i, j, k) -- the centre of voxel (i, j, k)
    in OpenVDB's convention -- maps to origin + (i*sx, j*sy, k*sz).

    OpenVDB matrices act on row vectors, so the translation is the fourth row.
    """
    sx, sy, sz = (float(s) for s in spacing)
    ox, oy, oz = (float(o) for o in origin)
    return vdb.createLinearTransform([
        [sx, 0.0, 0.0, 0.0],
        [0.0, sy, 0.0, 0.0],
        [0.0, 0.0, sz, 0.0],
        [ox, oy, oz, 1.0],
    ])


def dense_to_grid(grid, array):
    """Copies a dense array indexed [i][j][k] (shape (nx, ny, nz) for a scalar grid,
    (nx, ny, nz, 3) for a vector grid) into `grid` at index (0, 0, 0).

    Every voxel is left ACTIVE, whatever its value: copyFromArray marks a voxel
    inactive when it equals the background within `tolerance`, and a negative
    tolerance makes that test always false. That keeps the active bounding box equal
    to the full dense box even where the data is zero (invalid points, a zero mask).

    copyFromArray reads the buffer in C order and ignores numpy strides (a
    Fortran-ordered array comes out scrambled), hence ascontiguousarray.
    """
    array = np.ascontiguousarray(array, dtype=np.float32)
    if isinstance(grid, vdb.Vec3SGrid):
        grid.copyFromArray(array, ijk=(0, 0, 0), tolerance=(-1.0, -1.0, -1.0))
    else:
        grid.copyFromArray(array, ijk=(0, 0, 0), tolerance=-1.0)
    return grid


def make_grid(cls, name, array, transform, metadata=None):
    grid = cls()
    grid.name = name
    grid.transform = transform
    dense_to_grid(grid, array)
    for key, value in (metadata or {}).items():
        grid[key] = value
    return grid


def check_file(path, expected, probes, spacing, origin):
    """Reads `path` back and checks, for each grid name in `expected` (name -> dense
    numpy array [i][j][k]), the active voxel box, the transform and the values at
    every probe index. Raises AssertionError on any mismatch; returns the grids."""
    grids, _meta = vdb.readAll(path)
    by_name = {g.name: g for g in grids}
    dims = None
    for name, array in expected.items():
        assert name in by_name, f"{path}: grid {name!r} missing (has {sorted(by_name)})"
        g = by_name[name]
        nx, ny, nz = array.shape[:3]
        dims = (nx, ny, nz)
        box = g.evalActiveVoxelBoundingBox()
        assert tuple(box[0]) == (0, 0, 0) and tuple(box[1]) == (nx - 1, ny - 1, nz - 1), \
            f"{name}: active box {box} != (0,0,0)-({nx-1},{ny-1},{nz-1})"
        assert g.activeVoxelCount() == nx * ny * nz, f"{name}: {g.activeVoxelCount()} active voxels"
        vs = g.transform.voxelSize()
        assert np.allclose(vs, spacing, rtol=1e-6, atol=0), f"{name}: voxelSize {vs} != {spacing}"
        for ijk in [(0, 0, 0), (nx - 1, ny - 1, nz - 1)]:
            w = g.transform.indexToWorld(ijk)
            want = np.asarray(origin) + np.asarray(ijk) * np.asarray(spacing)
            assert np.allclose(w, want, rtol=1e-6, atol=1e-6), f"{name}: indexToWorld{ijk} = {w} != {want}"
        acc = g.getConstAccessor()
        for ijk in probes:
            got = np.asarray(acc.getValue(tuple(int(c) for c in ijk)), dtype=np.float32)
            want = np.asarray(array[tuple(ijk)], dtype=np.float32)
            assert np.array_equal(got, want, equal_nan=True), f"{name}{tuple(ijk)}: read {got}, numpy {want}"
    return by_name, dims


def probe_indices(shape, extra=(), count=24, seed=0):
    """Corner voxels, the centre, `extra` and some random voxels of a (nx, ny, nz) box."""
    nx, ny, nz = shape
    rng = np.random.default_rng(seed)
    out = [(i, j, k) for i in (0, nx - 1) for j in (0, ny - 1) for k in (0, nz - 1)]
    out.append((nx // 2, ny // 2, nz // 2))
    out.extend(tuple(int(c) for c in e) for e in extra)
    out.extend(zip(rng.integers(0, nx, count), rng.integers(0, ny, count), rng.integers(0, nz, count)))
    return out


def describe_transform(path, name):
    """The transform as read back from the file: info(), voxelSize, two corners."""
    g = vdb.read(path, name)
    box = g.evalActiveVoxelBoundingBox()
    lo, hi = box
    t = g.transform
    return {
        "info": " ".join(t.info().split()),
        "voxelSize": tuple(t.voxelSize()),
        "indexToWorld(lo)": tuple(t.indexToWorld(tuple(lo))),
        "indexToWorld(hi)": tuple(t.indexToWorld(tuple(hi))),
    }


def world_boxes(spacing, origin, dims):
    """(centre box, voxel-edge box) in world units: the centres of voxels 0 and n-1,
    and those pushed out by half a voxel (the box the voxels cover)."""
    s = np.asarray(spacing, dtype=float)
    o = np.asarray(origin, dtype=float)
    n = np.asarray(dims, dtype=float)
    cmin, cmax = o, o + (n - 1) * s
    return (cmin, cmax), (cmin - 0.5 * s, cmax + 0.5 * s)


def view_for_box(bmin, bmax, direction, fov_deg=30.0, margin=1.1):
    """An eye on the ray from the box centre along `direction`, far enough that the
    box's bounding sphere (times `margin`) fits a vertical field of view of fov_deg
    (and so any horizontal one at least as wide)."""
    bmin, bmax = np.asarray(bmin, float), np.asarray(bmax, float)
    c = 0.5 * (bmin + bmax)
    radius = 0.5 * np.linalg.norm(bmax - bmin)
    d = np.asarray(direction, float)
    d /= np.linalg.norm(d)
    dist = margin * radius / math.sin(math.radians(fov_deg) / 2)
    eye = c + dist * d
    return [round(float(x), 3) for x in eye], [round(float(x), 3) for x in c], float(dist)


def fmt3(v, p=6):
    return "(" + ", ".join(f"{float(x):.{p}g}" for x in v) + ")"
