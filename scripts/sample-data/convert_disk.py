#!/usr/bin/python3
"""Resamples ParaView's rotating-disk reactor CFD solution (disk_out_ref.ex2, an
Exodus II unstructured hexahedral mesh) onto a regular grid with VTK and writes it as
OpenVDB: a Vec3SGrid "V" (velocity), a FloatGrid "Temp" (temperature, NaN outside
the mesh) and a FloatGrid "mask" (1 inside the mesh,
0 outside), with one shared linear transform.

usage: /usr/bin/python3 convert_disk.py IN.ex2 OUT.vdb [--dims NX NY NZ]

Needs Debian's python3-vtk9, python3-openvdb and python3-numpy.
"""

import argparse
import os
import sys

import numpy as np
import pyopenvdb as vdb
import vtk
from vtk.util import numpy_support as ns

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vdb_common as vc  # noqa: E402

# 64 x 64 x 112 follows the mesh's aspect (11.5 x 11.5 x 20.16): the spacing is then
# 0.1825 x 0.1825 x 0.1816, nearly isotropic (but not exactly, so the transform is
# an anisotropic scale).
DEFAULT_DIMS = (64, 64, 112)


def read_exodus(path):
    """All point arrays of every element block, merged into one unstructured grid."""
    reader = vtk.vtkExodusIIReader()
    reader.SetFileName(path)
    reader.UpdateInformation()
    reader.SetAllArrayStatus(vtk.vtkExodusIIReader.NODAL, 1)
    reader.Update()
    mb = reader.GetOutput()
    append = vtk.vtkAppendFilter()
    append.MergePointsOn()
    it = mb.NewIterator()
    it.InitTraversal()
    leaves = 0
    while not it.IsDoneWithTraversal():
        ds = it.GetCurrentDataObject()
        if ds is not None and ds.GetNumberOfPoints() > 0:
            append.AddInputData(ds)
            leaves += 1
        it.GoToNextItem()
    if leaves == 0:
        raise SystemExit(f"convert_disk: {path}: no non-empty block")
    append.Update()
    ug = append.GetOutput()
    return ug, leaves


def resample(ug, dims):
    rs = vtk.vtkResampleToImage()
    rs.SetInputDataObject(ug)
    rs.SetUseInputBounds(True)
    rs.SetSamplingDimensions(*dims)
    rs.Update()
    return rs.GetOutput()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--dims", type=int, nargs=3, default=DEFAULT_DIMS)
    args = ap.parse_args()

    ug, leaves = read_exodus(args.input)
    pd = ug.GetPointData()
    names = [pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays())]
    for need in ("V", "Temp"):
        if need not in names:
            raise SystemExit(f"convert_disk: {args.input}: no point array {need} (has {names})")
    mesh_speed = np.linalg.norm(ns.vtk_to_numpy(pd.GetArray("V")), axis=1)
    print(f"disk: mesh {ug.GetNumberOfPoints()} points, {ug.GetNumberOfCells()} cells "
          f"in {leaves} block(s), point arrays {names}")
    print(f"disk: mesh bounds {vc.fmt3(ug.GetBounds())}, mesh |V| {mesh_speed.min():.6g} .. {mesh_speed.max():.6g}")

    img = resample(ug, tuple(args.dims))
    nx, ny, nz = img.GetDimensions()
    spacing = img.GetSpacing()
    origin = img.GetOrigin()
    ipd = img.GetPointData()
    # VTK image point id = i + nx*(j + ny*k): reshape to [k][j][i], transpose to [i][j][k].
    vel = ns.vtk_to_numpy(ipd.GetArray("V")).reshape(nz, ny, nx, 3).transpose(2, 1, 0, 3)
    valid = ns.vtk_to_numpy(ipd.GetArray("vtkValidPointMask")).reshape(nz, ny, nx).transpose(2, 1, 0) != 0
    vel = np.where(valid[..., None], vel, 0.0).astype(np.float32)
    # Temperature, undefined (NaN) outside the mesh: vlic maps non-finite scalars to
    # "undefined", outside any VOI range and below the fusion table's lowest entry.
    temp = ns.vtk_to_numpy(ipd.GetArray("Temp")).reshape(nz, ny, nx).transpose(2, 1, 0)
    temp = np.ascontiguousarray(np.where(valid, temp, np.nan).astype(np.float32))
    mask = valid.astype(np.float32)
    vel = np.ascontiguousarray(vel)
    mask = np.ascontiguousarray(mask)

    meta = {
        "source": "disk_out_ref.ex2 (ParaView/VTK test data, shipped in Debian's mayavi2 package)",
        "resampled_with": f"vtkResampleToImage {nx}x{ny}x{nz} over the mesh bounds",
    }
    xform = vc.linear_transform(spacing, origin)
    gv = vc.make_grid(vdb.Vec3SGrid, "V", vel, xform, meta)
    gm = vc.make_grid(vdb.FloatGrid, "mask", mask, xform.deepCopy(), meta)
    # copyFromArray drops NaN voxels to the background: write 0 there, then NaN voxel by
    # voxel (all stay active).
    gt = vc.make_grid(vdb.FloatGrid, "Temp", np.nan_to_num(temp, nan=0.0), xform.deepCopy(), meta)
    acc = gt.getAccessor()
    for ijk in np.argwhere(~valid):
        acc.setValueOn(tuple(int(c) for c in ijk), float("nan"))
    tmp = args.output + ".tmp"
    vdb.write(tmp, [gv, gm, gt], metadata={"dataset": "disk", "dims": f"{nx} {ny} {nz}"})

    # Read back: the boxes, the transform and values at corners, centre, random
    # voxels and the fastest voxel must equal the numpy arrays exactly.
    speed = np.linalg.norm(vel, axis=3)
    fastest = np.unravel_index(int(np.argmax(speed)), speed.shape)
    first_invalid = np.argwhere(~valid)[:1]
    probes = vc.probe_indices((nx, ny, nz), extra=[fastest, *first_invalid])
    vc.check_file(tmp, {"V": vel, "mask": mask, "Temp": temp}, probes, spacing, origin)
    os.replace(tmp, args.output)

    t = vc.describe_transform(args.output, "V")
    centres, edges = vc.world_boxes(spacing, origin, (nx, ny, nz))
    vs = speed[valid]
    print(f"disk: wrote {args.output}: grids V (Vec3SGrid), mask and Temp (FloatGrid)")
    print(f"disk: Temp over valid voxels {np.nanmin(temp):.6g} .. {np.nanmax(temp):.6g}")
    print(f"disk: dims {nx} x {ny} x {nz} ({nx*ny*nz} voxels), spacing {vc.fmt3(spacing)}")
    print(f"disk: voxel-centre bbox {vc.fmt3(centres[0])} .. {vc.fmt3(centres[1])}")
    print(f"disk: voxel-edge bbox   {vc.fmt3(edges[0])} .. {vc.fmt3(edges[1])}")
    print(f"disk: transform read back: {t['info']}")
    print(f"disk:   voxelSize {vc.fmt3(t['voxelSize'])}, indexToWorld(0,0,0) {vc.fmt3(t['indexToWorld(lo)'])}, "
          f"indexToWorld({nx-1},{ny-1},{nz-1}) {vc.fmt3(t['indexToWorld(hi)'])}")
    print(f"disk: valid voxels {int(valid.sum())} of {valid.size} ({valid.mean():.4f})")
    print(f"disk: |V| over valid voxels {vs.min():.6g} .. {vs.max():.6g} (mean {vs.mean():.6g}); "
          f"fastest voxel {tuple(int(c) for c in fastest)}")
    print(f"disk: per component min {vc.fmt3(vel[valid].min(axis=0))} max {vc.fmt3(vel[valid].max(axis=0))}")
    print(f"disk: read-back check passed at {len(probes)} voxels per grid")
    eye, target, dist = vc.view_for_box(edges[0], edges[1], direction=(1.0, -1.2, 0.45))
    print(f"disk: suggested view (fov 30, up +z): eye {eye} target {target} (distance {dist:.4g})")


if __name__ == "__main__":
    main()
