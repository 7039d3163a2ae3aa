#!/usr/bin/env python3
"""Writes the example mesh of the cavity-ring scene: a torus as a binary STL.

A closed, edge-manifold mesh of genus one (a clip solid whose hole a parity test must
get right), in the unit box of the analytic cavity: centre (0.5, 0.5, 0.5), axis z,
ring radius 0.28, tube radius 0.12, 48 x 24 quads split into 2304 triangles, each wound
counter-clockwise seen from outside. Deterministic: the same bytes on every run, so a
test can check that the committed file is this script's output.

Usage: scripts/make-example-mesh.py [OUT]   (default scenes/meshes/ring.stl)
"""
import math
import os
import struct
import sys

RING, TUBE = 0.28, 0.12
NU, NV = 48, 24
CENTRE = (0.5, 0.5, 0.5)


def point(i, j):
    # Indices taken modulo the counts: the seam's vertices are the same floats.
    u = 2.0 * math.pi * (i % NU) / NU
    v = 2.0 * math.pi * (j % NV) / NV
    r = RING + TUBE * math.cos(v)
    return (CENTRE[0] + r * math.cos(u), CENTRE[1] + r * math.sin(u), CENTRE[2] + TUBE * math.sin(v))


def normal(a, b, c):
    e1 = [b[k] - a[k] for k in range(3)]
    e2 = [c[k] - a[k] for k in range(3)]
    n = (e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0])
    length = math.sqrt(sum(x * x for x in n)) or 1.0
    return tuple(x / length for x in n)


def triangles():
    for i in range(NU):
        for j in range(NV):
            p00, p10, p11, p01 = point(i, j), point(i + 1, j), point(i + 1, j + 1), point(i, j + 1)
            # (u, v) runs counter-clockwise seen from outside the tube.
            yield p00, p10, p11
            yield p00, p11, p01


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "scenes", "meshes", "ring.stl")
    tris = list(triangles())
    data = bytearray(b"vlic example mesh: torus, scripts/make-example-mesh.py".ljust(80, b" "))
    data += struct.pack("<I", len(tris))
    for a, b, c in tris:
        data += struct.pack("<3f", *normal(a, b, c))
        for p in (a, b, c):
            data += struct.pack("<3f", *p)
        data += struct.pack("<H", 0)
    with open(out, "wb") as f:
        f.write(data)
    print(f"make-example-mesh: {len(tris)} triangles, {len(data)} bytes -> {out}")


if __name__ == "__main__":
    main()
