// What a frame did: the renderer's figures of one render() (renderer.h), carried with the
// encoded frame to benchmarks and the stats message without the renderer's header.
#pragma once

namespace vlic::renderer {

/// What the last frame did, for benchmarks and the stats message.
struct FrameStats {
  int slices = 0;                  // slicing: slices drawn
  double occupied_fraction = 1;    // bricks the tables, aux range and time window leave visible
  bool skipped = false;            // empty-space skipping was applied
  int stencil_slices = 0;          // stencil clipping: slices that ran the stencil pass
  int stencil_triangles = 0;       // stencil clipping: the clip mesh's triangles (each pass draws those of its slab)
  bool read_packed = false;        // the frame read the packed volume (animation, time window), not the LIC alone
  bool read_pairs = false;         // ray casting read the LIC's z-pairs
  bool read_aux_pairs = false;     // ray casting read the aux volume's z-pairs
  long translucent_fragments = 0;  // ray casting: fragments of translucent meshes listed (in front of opaque ones)
  int translucent_slabs = 0;       // slicing: slabs between slices that drew translucent triangles
};

}  // namespace vlic::renderer
