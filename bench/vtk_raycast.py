#!/usr/bin/python3
"""VTK 9's vtkGPUVolumeRayCastMapper on the volume, table and camera path that
vlic-bench-render writes: the comparison row of docs/performance.md.

Run under xvfb-run with Debian's python3-vtk9 (/usr/bin/python3). Prints one line
`ms_med=<median ms per frame> frames=<n>`. The time is that of RenderWindow.Render()
with a glFinish (VTK's pixels stay on the GPU; vlic's figures include the read-back).
"""
import argparse
import statistics
import sys
import time

import vtk
from vtk.util import numpy_support  # noqa: F401  (checks numpy is present)
import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--raw", required=True, help="8-bit volume, x fastest")
    ap.add_argument("--dims", type=int, nargs=3, required=True)
    ap.add_argument("--spacing", type=float, nargs=3, required=True)
    ap.add_argument("--origin", type=float, nargs=3, required=True, help="centre of voxel 0")
    ap.add_argument("--lut", required=True, help="256 lines 'r g b a', 0..255, alpha per voxel length")
    ap.add_argument("--cameras", required=True, help="lines 'ex ey ez tx ty tz ux uy uz fov'")
    ap.add_argument("--step", type=float, default=1.0, help="sample distance, voxels")
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=400)
    a = ap.parse_args()

    nx, ny, nz = a.dims
    data = np.fromfile(a.raw, dtype=np.uint8)
    if data.size != nx * ny * nz:
        sys.exit(f"vtk_raycast: {a.raw} has {data.size} bytes, expected {nx * ny * nz}")
    img = vtk.vtkImageData()
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*a.spacing)
    img.SetOrigin(*a.origin)
    arr = numpy_support.numpy_to_vtk(data, deep=True, array_type=vtk.VTK_UNSIGNED_CHAR)
    img.GetPointData().SetScalars(arr)

    lut = [list(map(int, line.split())) for line in open(a.lut) if line.strip()]
    if len(lut) != 256:
        sys.exit("vtk_raycast: the table needs 256 lines")
    color = vtk.vtkColorTransferFunction()
    opacity = vtk.vtkPiecewiseFunction()
    for i, (r, g, b, al) in enumerate(lut):
        color.AddRGBPoint(i, r / 255.0, g / 255.0, b / 255.0)
        opacity.AddPoint(i, al / 255.0)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()
    voxel = min(a.spacing)
    prop.SetScalarOpacityUnitDistance(voxel)  # alpha is per voxel length, as in vlic

    mapper = vtk.vtkGPUVolumeRayCastMapper()
    mapper.SetInputData(img)
    mapper.SetAutoAdjustSampleDistances(False)
    mapper.SetSampleDistance(a.step * voxel)
    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)

    ren = vtk.vtkRenderer()
    ren.AddVolume(volume)
    ren.SetBackground(0.08, 0.08, 0.10)
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(a.width, a.height)
    win.AddRenderer(ren)
    cam = ren.GetActiveCamera()

    cams = [list(map(float, line.split())) for line in open(a.cameras) if line.strip()]
    times = []
    for i in range(a.warmup + len(cams)):
        c = cams[i % len(cams)]
        cam.SetPosition(*c[0:3])
        cam.SetFocalPoint(*c[3:6])
        cam.SetViewUp(*c[6:9])
        cam.SetViewAngle(c[9])
        ren.ResetCameraClippingRange()
        t0 = time.perf_counter()
        win.Render()
        win.WaitForCompletion()
        t1 = time.perf_counter()
        if i >= a.warmup:
            times.append((t1 - t0) * 1000.0)
    print(f"ms_med={statistics.median(times):.3f} frames={len(times)}")


if __name__ == "__main__":
    main()
