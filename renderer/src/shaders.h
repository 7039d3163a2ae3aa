// The renderer's GLSL, one file each in renderer/shaders/ (slice_vertex.glsl is
// kSliceVertex), embedded at build time by cmake/EmbedShaders.cmake. Those without a
// #version line are pieces: VolumeRenderer::program() puts each after the version and
// the VLIC_* defines of its variant.
#pragma once

namespace vlic::renderer::shader {

// ---- slicing ------------------------------------------------------------------------------

extern const char kSliceVertex[];

// Classification shared by both methods: the premultiplied, opacity-corrected colour of
// the sample at texture coordinate tc (zero where nothing is drawn).
extern const char kClassify[];

// Post-classification: trilinear sample, then the table (entry centres at (i + 0.5) / 256).
// The table arrives opacity-corrected and premultiplied (classified_lut), so that
// interpolating between entries blends premultiplied colours and no fragment runs pow()
// (but those of VLIC_OFFAXIS).
//
// VLIC_OFFAXIS (perspective views only): the table is corrected to the slice spacing, but
// the ray through a pixel at angle theta from the view axis crosses consecutive planar
// slices spacing / cos(theta) apart. The final sample (fusion composited in, whatever the
// table path) gets the opacity a' = 1 - (1 - a)^k, k = 1 / cos(theta), and its
// premultiplied colour the same ratio a' / a. k = |r| / (r . view direction) with r the
// vector from the eye to the fragment's point on its slice, a perspective-correct varying:
// linear in the slice's plane, so exact at every fragment and on slices the clipper cut
// (a noperspective varying of the screen position was wrong there, near an eye inside the
// volume; k from gl_FragCoord was right too, and not faster in development A/B runs).
extern const char kSliceFragment[];

// ---- opaque meshes ------------------------------------------------------------------------

extern const char kMeshVertex[];

// A head-light: ambient 0.3 plus diffuse 0.7 from the eye, both faces lit; translucent
// meshes premultiplied by their opacity. Both mesh fragment shaders follow it.
extern const char kMeshShade[];

// Meshes drawn into the frame, cut to one slab between slices per draw (translucent
// meshes in slicing; the others draw whole).
extern const char kMeshFragment[];

// Translucent meshes for ray casting: every fragment in front of the opaque meshes into
// its pixel's linked list (an A-buffer), in one pass.
extern const char kMeshListFragment[];

// ---- stencil clipping (paper §7) ---------------------------------------------------------

// The part of the closed clip mesh between the current slice and the previous one
// (u_slice.w <= dot(n, x) < u_prev), counted by parity into the stencil buffer. Slices run
// back to front, so the stencil then holds the parity of every surface beyond the current
// slice: odd where the slice's point lies inside the mesh. The slab is cut per fragment,
// not by clipping: every slab rasterises the same, unclipped triangles, so a pixel's d is
// the same number in each and lands in exactly one half-open slab (clipped pieces would
// meet along edges interpolated from different ends, and a crack or an overlap there
// would stay in the parity for every nearer slice).
extern const char kStencilVertex[];
extern const char kStencilFragment[];

// ---- ray casting --------------------------------------------------------------------------

// One triangle covering the viewport; no vertex buffer.
extern const char kRayVertex[];

// Front to back along the ray from the eye through the pixel centre, samples at
// eye-anchored distances k * u_step (so that camera motion does not make the sample
// pattern crawl), early termination at opacity 0.998. With skipping, a sample in a brick
// the table leaves empty jumps to the first sample past the brick: only samples that
// contribute exactly nothing are skipped.
extern const char kRayFragment[];

// ---- filter probe -------------------------------------------------------------------------

// The four test points of filtered_r8_is_quantised: weights whose exact interpolation
// between 0 and 255 is no whole number.
extern const char kQuantProbeFragment[];

}  // namespace vlic::renderer::shader
