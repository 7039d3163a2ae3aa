#!/usr/bin/python3
"""Converts the U and V winds of GrADS's example model output (model.ctl +
model.dat, Debian's grads package) at one time step into OpenVDB: a Vec3SGrid
"wind" holding (U, V, 0) RAW -- the UNDEF value -2.56e33 is kept wherever the file
has it, on purpose: the C++ loader has to treat it as a masked region -- and a
FloatGrid "mask", 1 where both U and V are defined, 0 elsewhere.

usage: /usr/bin/python3 convert_grads.py MODEL.ctl OUT.vdb [--time T] [--dz DEG]

World coordinates: x = longitude in degrees, y = latitude in degrees (the XDEF /
YDEF spacings), z = level index times DZ (default 15 "degrees" per level, so that
the 7 levels span 105 units against 360 x 184: a visible slab rather than a sheet).
Level 0 is the first ZDEF level (1000 hPa, the bottom); z grows upwards.

Needs Debian's python3-openvdb and python3-numpy.
"""

import argparse
import os
import sys

import numpy as np
import pyopenvdb as vdb

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import grads_ctl  # noqa: E402
import vdb_common as vc  # noqa: E402

DEFAULT_DZ = 15.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("ctl")
    ap.add_argument("output")
    ap.add_argument("--time", type=int, default=0)
    ap.add_argument("--dz", type=float, default=DEFAULT_DZ)
    args = ap.parse_args()

    ctl = grads_ctl.parse_ctl(args.ctl)
    xd, yd, zd = ctl["xdef"], ctl["ydef"], ctl["zdef"]
    if xd["kind"] != "linear" or yd["kind"] != "linear":
        raise SystemExit("convert_grads: XDEF and YDEF must be LINEAR for a linear transform")
    print(f"grads: {os.path.basename(args.ctl)}: \"{ctl['title']}\", DSET {os.path.relpath(ctl['dset'])}")
    print(f"grads: XDEF {xd['n']} LINEAR {xd['start']:g} {xd['step']:g}, YDEF {yd['n']} LINEAR "
          f"{yd['start']:g} {yd['step']:g}, ZDEF {zd['n']} {zd['kind'].upper()} {' '.join(f'{v:g}' for v in zd['values'])}, "
          f"TDEF {ctl['tdef']['n']} from {ctl['tdef']['start']} by {ctl['tdef']['step']}")
    print(f"grads: UNDEF {ctl['undef']:g}, byte order {ctl['byteorder_named']} ({ctl['byteorder']}), "
          f"sequential {ctl['sequential']}, headers file/time/xy {ctl['fileheader']}/{ctl['theader']}/{ctl['xyheader']}, "
          f"vars {', '.join('%s(%d)' % (x['name'], x['levels']) for x in ctl['vars'])}")
    print(f"grads: data file {os.path.getsize(ctl['dset'])} bytes = the size the descriptor implies")

    u = grads_ctl.read_var(ctl, "U", args.time)
    v = grads_ctl.read_var(ctl, "V", args.time)
    assert u.shape == v.shape, (u.shape, v.shape)
    nx, ny, nz = u.shape
    u_und = grads_ctl.undef_mask(ctl, u)
    v_und = grads_ctl.undef_mask(ctl, v)
    u32 = np.float32(ctl["undef"])
    assert int(u_und.sum()) == int((u == u32).sum()) and int(v_und.sum()) == int((v == u32).sum()), \
        "UNDEF values in the file are not exactly float32(UNDEF)"
    defined = ~(u_und | v_und)

    wind = np.zeros((nx, ny, nz, 3), dtype=np.float32)
    wind[..., 0] = u
    wind[..., 1] = v
    mask = defined.astype(np.float32)

    spacing = (xd["step"], yd["step"], args.dz)
    origin = (xd["start"], yd["start"], 0.0)
    meta = {
        "source": "GrADS example model.dat/model.ctl (Debian package grads, /usr/share/doc/grads/examples)",
        "time_index": str(args.time),
        "levels_hPa": " ".join(f"{x:g}" for x in zd["values"]),
        "undefined_value": f"{ctl['undef']:g}",
        "z_units": f"{args.dz:g} per level (level index * dz), x/y in degrees lon/lat",
    }
    xform = vc.linear_transform(spacing, origin)
    gw = vc.make_grid(vdb.Vec3SGrid, "wind", wind, xform, meta)
    gm = vc.make_grid(vdb.FloatGrid, "mask", mask, xform.deepCopy(), meta)
    tmp = args.output + ".tmp"
    vdb.write(tmp, [gw, gm], metadata={"dataset": "grads", "dims": f"{nx} {ny} {nz}"})

    first_undef = np.argwhere(~defined)[:3]
    probes = vc.probe_indices((nx, ny, nz), extra=list(first_undef))
    vc.check_file(tmp, {"wind": wind, "mask": mask}, probes, spacing, origin)
    # The undefined value must have survived the round trip bit for bit.
    g = vdb.read(tmp, "wind")
    acc = g.getConstAccessor()
    for ijk in first_undef:
        val = acc.getValue(tuple(int(c) for c in ijk))
        assert np.float32(val[0]) == u32 or np.float32(val[1]) == u32, (ijk, val)
    os.replace(tmp, args.output)

    t = vc.describe_transform(args.output, "wind")
    centres, edges = vc.world_boxes(spacing, origin, (nx, ny, nz))
    speed = np.hypot(u[defined].astype(np.float64), v[defined].astype(np.float64))
    print(f"grads: wrote {args.output}: grids wind (Vec3SGrid, raw (U, V, 0)), mask (FloatGrid), time index {args.time}")
    print(f"grads: dims {nx} x {ny} x {nz} ({nx*ny*nz} voxels), spacing {vc.fmt3(spacing)} "
          f"(x, y degrees; z {args.dz:g} per level)")
    print(f"grads: voxel-centre bbox {vc.fmt3(centres[0])} .. {vc.fmt3(centres[1])}")
    print(f"grads: voxel-edge bbox   {vc.fmt3(edges[0])} .. {vc.fmt3(edges[1])}")
    print(f"grads: transform read back: {t['info']}")
    print(f"grads:   voxelSize {vc.fmt3(t['voxelSize'])}, indexToWorld(0,0,0) {vc.fmt3(t['indexToWorld(lo)'])}, "
          f"indexToWorld({nx-1},{ny-1},{nz-1}) {vc.fmt3(t['indexToWorld(hi)'])}")
    print(f"grads: undefined values: U {int(u_und.sum())}, V {int(v_und.sum())} of {u.size} each; "
          f"voxels with U or V undefined {int((~defined).sum())} ({(~defined).mean():.4f}); "
          f"U and V undefined at the same voxels: {bool(np.array_equal(u_und, v_und))}")
    print("grads: undefined voxels per level: " + ", ".join(
        f"{zd['values'][k]:g} hPa {int((~defined[:, :, k]).sum())}" for k in range(nz)))
    print(f"grads: mask: {int(defined.sum())} defined voxels ({defined.mean():.4f})")
    if any(x["name"].upper() == "PS" for x in ctl["vars"]) and zd["kind"] == "levels":
        ps = grads_ctl.read_var(ctl, "PS", args.time)[:, :, 0]
        below = np.stack([ps < p for p in zd["values"]], axis=2)
        print(f"grads: undefined exactly where surface pressure PS < the level (below ground): "
              f"{bool(np.array_equal(below, ~defined))}; PS {ps.min():.6g} .. {ps.max():.6g} hPa")
    print(f"grads: defined U {u[~u_und].min():.6g} .. {u[~u_und].max():.6g}, "
          f"V {v[~v_und].min():.6g} .. {v[~v_und].max():.6g}; |(U,V)| {speed.min():.6g} .. {speed.max():.6g} "
          f"(mean {speed.mean():.6g}) m/s")
    print(f"grads: read-back check passed at {len(probes)} voxels per grid (undefined values bit-exact)")
    eye, target, dist = vc.view_for_box(edges[0], edges[1], direction=(0.3, -1.0, 0.75))
    print(f"grads: suggested view (fov 30, up +z): eye {eye} target {target} (distance {dist:.4g})")


if __name__ == "__main__":
    main()
