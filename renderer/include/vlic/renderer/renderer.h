// Direct volume rendering of an 8-bit volume into an FBO by one of two GL methods behind
// one interface: view-aligned 3D-texture slicing blended back to front (paper §3) and
// single-pass ray casting front to back with early ray termination. Both classify
// through the view's 256-entry table (paper §4), honour up to six clip planes (paper §5)
// and skip bricks the table makes transparent.
#pragma once

#include "vlic/flow/volume.h"
#include "vlic/renderer/arrow_plot.h"
#include "vlic/renderer/classify.h"
#include "vlic/renderer/egl_context.h"
#include "vlic/renderer/frame_stats.h"
#include "vlic/renderer/gl_object.h"
#include "vlic/renderer/mesh.h"
#include "vlic/renderer/view_state.h"

#include <glm/mat4x4.hpp>

#include <cstdint>
#include <map>
#include <span>

namespace vlic::renderer {

struct SlabBins;  // internal/slab_bins.h: stencil clipping's triangles by slab

/// How classification reads its tables.
enum class TableFetch {
  kAuto,      // kTexel where this GL's clamp-to-edge R8 filter returns values on the 8-bit grid
              // (a software sampler: llvmpipe's), else kFiltered
  kFiltered,  // linear filter between entries (exact for any LIC value)
  kTexel,     // one texelFetch of entry round(255 v): the filtered lookup exactly wherever v is
              // k / 255, else the nearest entry (v rounded to the 8-bit grid)
};

/// The wrap mode the ray caster samples the trilinear volumes with (a sampler object; the
/// textures themselves, and so slicing, clamp to the edge). Both give the same texels for
/// the coordinates in [0, 1] that rendering samples; they differ in which of llvmpipe's
/// two samplers filters: its 8-bit fixed-point sampler takes 8-bit textures whose wrap
/// modes are all clamp-to-edge or repeat, its float sampler every other texture, and the
/// float one is the cheaper for these volumes (docs/design.md). GPUs filter both alike.
enum class VolumeWrap {
  kMirrorClampToEdge,  // GL_MIRROR_CLAMP_TO_EDGE: llvmpipe's float sampler
  kClampToEdge,        // GL_CLAMP_TO_EDGE: llvmpipe's 8-bit sampler
};

/// How the ray caster reads a plain (unmasked) LIC volume and a plain aux volume
/// (VolumeRenderer::upload, upload_packed's `unpacked` copy, upload_aux without
/// zero_undefined). Masked volumes, an aux volume with zero_undefined, the packed RGBA8
/// texture and the arrival times stay 3D textures.
enum class RayVolumeLayout {
  // A second copy as an RG8 2D array texture whose layer z holds voxels z and z + 1 of
  // every (x, y) (the last layer its own voxels twice): one bilinear fetch at layer
  // floor(z) and a mix at z's fraction is the trilinear sample, from 4 texel reads instead
  // of 8. Twice the volume's bytes on the GPU beside the 3D texture.
  kZPairs,
  k3D,  // the 3D texture that slicing reads: 8 texel reads a sample, no second copy
};

struct RendererOptions {
  int max_image_size = 4096;  // largest width or height, pixels (not range-checked here;
                              // the server's --max-image-size takes [16, 16384])
  TableFetch table_fetch = TableFetch::kAuto;
  VolumeWrap ray_volume_wrap = VolumeWrap::kMirrorClampToEdge;
  RayVolumeLayout ray_volume_layout = RayVolumeLayout::kZPairs;
};

/// Whether the current context's linear filter returns a clamp-to-edge R8 3D texture's
/// values on the 8-bit grid (k / 255; llvmpipe's 8-bit sampler does) rather than
/// interpolated in finer steps (GPUs). Renders 4 pixels; needs a current context.
[[nodiscard]] bool filtered_r8_is_quantised();

/// A second volume of a GpuVolume's grid (VolumeRenderer::upload_aux): a scalar that the
/// render-time volume of interest or fusion reads (ViewState::AuxRange::aux,
/// ViewState::fusion_aux).
struct GpuAux {
  GlTexture texture{NoCreate};
  BrickGrid bricks;
  bool masked = false;  // byte 0 means undefined: RG8 with the mask in G
  // The ray caster's z-pairs, as GpuVolume::ray_pairs are of the LIC (unset where the
  // layout is k3D, the volume is masked, it exceeds the 2D array limits or the GL had no
  // memory for it).
  GlTexture pairs{NoCreate};
};

/// A volume uploaded as a 3D texture, with its placement and its min/max bricks.
/// Where the volume holds the value 0 ("outside the volume of interest") it is uploaded
/// as RG8 with the mask in G, and samples interpolate only the inside voxels: the value is
/// R / G and a sample with G < 1/2 is outside. Plain trilinear sampling would blend the
/// inside values with 0 and draw a dark, voxel-stepped rim at the VOI's border.
struct GpuVolume {
  GlTexture texture{NoCreate};
  bool masked = false;  // the volume has 0 voxels: RG8 with the mask in G
  // RayVolumeLayout::kZPairs: the ray caster's copy of the LIC, an RG8 2D array of z-pairs
  // (voxel z, then z + 1). Unset where the option is k3D, the volume is masked, it
  // exceeds this GL's 2D array limits or the GL had no memory for it (upload_packed: also
  // where `unpacked` is unset); then rays read `texture` (or `unpacked`).
  GlTexture ray_pairs{NoCreate};
  // R8UI, one texel per brick: written anew by every ray-cast frame with skipping.
  GlTexture occupancy{NoCreate};
  flow::Dims dims;
  flow::Placement placement;
  BrickGrid bricks;
  // The aux volumes of the same grid by slot (VolumeRenderer::upload_aux; a slot without
  // a texture is empty): the scalars of the render-time volume of interest and of fusion,
  // each of which reads its own slot.
  std::vector<GpuAux> aux;
  /// Aux volume `slot`, or null where the slot is outside the list or empty.
  [[nodiscard]] const GpuAux* aux_at(int slot) const {
    return slot >= 0 && static_cast<std::size_t>(slot) < aux.size() && aux[static_cast<std::size_t>(slot)].texture
               ? &aux[static_cast<std::size_t>(slot)]
               : nullptr;
  }
  // Clip solids of the same grid by slot (upload_solid; texture clipping by a closed
  // mesh): R8, 1/2 + signed distance / (2 band), inside from 1/2, with their bricks.
  struct GpuSolid {
    GlTexture texture{NoCreate};
    BrickGrid bricks;
  };
  std::vector<GpuSolid> solids;
  /// Solid `slot`, or null where the slot is outside the list or empty.
  [[nodiscard]] const GpuSolid* solid_at(int slot) const {
    return slot >= 0 && static_cast<std::size_t>(slot) < solids.size() && solids[static_cast<std::size_t>(slot)].texture
               ? &solids[static_cast<std::size_t>(slot)]
               : nullptr;
  }
  // Animation data of the same grid, only where the scene has time surfaces: the subset
  // index per voxel (R8 read with GL_NEAREST: the nearest voxel's; upload_subsets) and the arrival time
  // (RG16: mask * tau / tau_max and the mask, interpolated like the masked LIC, so that the
  // region's border is smooth; upload_arrival).
  GlTexture subsets{NoCreate};
  GlTexture arrival{NoCreate};
  double tau_max = 0.0;
  BrickGrid arrival_bricks;  // of arrival_bytes(): skipping what the time window clips away
  // upload_packed(): the texture is RGBA8 (LIC * mask, mask, tau / tau_max, reached), tau
  // extended one voxel past the reached region: one fetch gives a sample its LIC, its
  // arrival time and its Eulerian subset. `unpacked` keeps the LIC alone as upload() makes
  // it (R8, or RG8 when masked; with `ray_pairs` beside it), and frames that need neither
  // the subsets nor the time window read that: the RGBA8 fetch costs them nothing. Unset
  // where the GL had no memory for the copy; then every frame reads `texture`.
  bool packed = false;
  GlTexture unpacked{NoCreate};
  double time_dt = 0.0;  // the time surfaces' step: subsets are floor(tau / dt) + 1
};

/// The GPU bytes of `vol`'s textures by part, from their sizes and formats (parts it lacks
/// left out): "volume" (the LIC as rays and slices read it: R8, RG8 masked, RGBA8 packed),
/// "unpacked" (a packed volume's plain copy), "ray_pairs" (z-pairs of the LIC), "time"
/// (subsets and arrival times), "scalars" (aux volumes, with their z-pairs), "solids",
/// "bricks" (the occupancy texture).
[[nodiscard]] std::vector<std::pair<std::string, std::uint64_t>> gpu_bytes(const GpuVolume& vol);

/// How many layers of translucent meshes a ray-cast frame composites per pixel: the
/// nearest kMaxTranslucentLayers of the first kMaxTranslucentWalk fragments in the pixel's
/// list; the others are not drawn. Slicing draws every layer.
inline constexpr int kMaxTranslucentLayers = 8;
inline constexpr int kMaxTranslucentWalk = 64;

/// Triangles uploaded for drawing, composited with the volume by depth: opaque, or
/// translucent (opacity below 1).
struct GpuMesh {
  GlVertexArray vao{NoCreate};
  GlBuffer vertices{NoCreate};
  GlBuffer indices{NoCreate};
  std::int32_t index_count = 0;
  // Arrow plots (upload_arrows): each vertex's arrow start, vertex attribute 3, about which
  // ViewState::arrow_length_scale scales the arrows; none for other meshes.
  GlBuffer anchors{NoCreate};
  bool lit = true;       // head-light shading; false: flat colour
  bool clipped = false;  // cut by the view's clip planes (surfaces), or not (arrow plots)
  // Below 1: translucent, over the volume at its depth in the volume (render()); a mesh's
  // opacity may change from frame to frame.
  float opacity = 1.0f;
  // Every mesh keeps its triangles on the CPU too (the positions as uploaded): stencil
  // clipping and translucent slicing sort them into the slabs between slices every frame.
  std::vector<glm::vec3> cpu_positions;
  std::vector<std::uint32_t> cpu_indices;
  glm::dvec3 lo{0.0}, hi{0.0};  // bounds of the vertices: the frame's depth range covers them
};

/// The projection and view matrices of a frame; exposed so that tests can project the
/// bounding box the same way the renderer does.
struct FrameMatrices {
  glm::dmat4 view{1.0};
  glm::dmat4 projection{1.0};
  double near_dist = 0.0;
  double far_dist = 0.0;
};

/// Matrices for `cam` looking at the box [lo, hi] with the given aspect ratio: near and
/// far planes bracket the box (near clamped to a small fraction of far when the eye is
/// inside it). Checks nothing and throws nothing: a degenerate camera (check_view refuses
/// it) gives non-finite matrices.
[[nodiscard]] FrameMatrices frame_matrices(const Camera& cam, double aspect, const glm::dvec3& lo,
                                           const glm::dvec3& hi);

/// Owns the GL objects of rendering; every method runs on the thread where `ctx` is
/// current. Pinned: the context outlives it.
class VolumeRenderer {
 public:
  explicit VolumeRenderer(const EglContext& ctx, const RendererOptions& opt = {});
  ~VolumeRenderer();
  VolumeRenderer(const VolumeRenderer&) = delete;
  VolumeRenderer& operator=(const VolumeRenderer&) = delete;

  /// Uploads `vol` as a trilinear 3D texture (R8, or RG8 with the mask in G where it holds
  /// 0: GpuVolume::masked), its bricks and, with RayVolumeLayout::kZPairs, the ray
  /// caster's z-pair copy where it can (GpuVolume::ray_pairs). Throws RendererError when
  /// the volume exceeds GL_MAX_3D_TEXTURE_SIZE (or on a GL error).
  [[nodiscard]] GpuVolume upload(const flow::ByteVolume& vol, const flow::Placement& placement);

  /// Uploads `aux` (same dims as `vol`) as aux volume `slot` of `vol` (GpuVolume::aux),
  /// replacing what that slot held. With `zero_undefined`, byte 0 means undefined: the
  /// volume goes up as RG8 with that mask in G and interpolates over defined voxels only
  /// (like the masked LIC), and an undefined sample is outside every aux range and shows
  /// no fusion colour. Throws RendererError when the sizes differ or the slot is outside
  /// [0, kMaxAuxVolumes).
  void upload_aux(GpuVolume& vol, const flow::ByteVolume& aux, bool zero_undefined = false, int slot = 0);

  /// Uploads the subset index of every voxel (0: none) for colour-table animation.
  /// Throws RendererError when the sizes differ.
  void upload_subsets(GpuVolume& vol, const flow::ByteVolume& subsets);

  /// Uploads a clip solid (flow::solid_volume of a closed mesh on the volume's grid) into
  /// `slot` of GpuVolume::solids, for texture clipping by it (GeometryClip::solid).
  /// Throws RendererError for a slot outside [0, kMaxSolids), another size than the
  /// volume's, or no memory for it (the slot's old solid then stays).
  void upload_solid(GpuVolume& vol, const flow::ByteVolume& solid, int slot);

  /// Uploads the arrival time tau of every voxel for clipping by time volumes; values
  /// outside [0, tau_max] (not reached, infinite, NaN) count as outside every window.
  /// Throws RendererError when the sizes differ or tau_max is not positive and finite.
  void upload_arrival(GpuVolume& vol, const flow::ScalarVolume& tau, double tau_max);

  /// Uploads `lic` with the arrival times packed beside it (RGBA8), for scenes that animate
  /// with their Eulerian subsets (floor(tau / dt) + 1, from the interpolated tau): colour
  /// tables and time windows then cost no texture fetch of their own. Throws
  /// RendererError as upload() and upload_arrival() do, or for dt outside (0, tau_max].
  [[nodiscard]] GpuVolume upload_packed(const flow::ByteVolume& lic, const flow::Placement& placement,
                                        const flow::ScalarVolume& tau, double tau_max, double dt);

  /// Uploads triangles (3 indices each, every index < vertices.size()), keeping a CPU copy
  /// of them (GpuMesh::cpu_positions, cpu_indices); `opacity` below 1 makes them
  /// translucent (GpuMesh::opacity). Throws RendererError for an out-of-range
  /// index, a non-finite vertex or an opacity outside (0, 1].
  [[nodiscard]] GpuMesh upload_mesh(std::span<const MeshVertex> vertices, std::span<const std::uint32_t> indices,
                                    bool lit = true, bool clipped = false, float opacity = 1.0f);

  /// Uploads an arrow plot (build_arrows) with its anchors, lit and not clipped, so that
  /// ViewState::arrow_length_scale animates its length. Throws RendererError as
  /// upload_mesh() does, or when the anchors are not one finite point per vertex.
  [[nodiscard]] GpuMesh upload_arrows(const ArrowMesh& mesh);

  /// Uploads a closed mesh for stencil clipping (render()'s `clip_mesh`): upload_mesh() of
  /// its positions, unlit. Throws RendererError as upload_mesh() does.
  [[nodiscard]] GpuMesh upload_clip_mesh(std::span<const glm::vec3> positions, std::span<const std::uint32_t> indices);

  /// Renders one frame: the opaque `meshes` first (depth-tested), then the volume in
  /// front of them (slices behind a surface fail the depth test; rays end at it). The
  /// translucent `meshes` (opacity below 1) are composited with the volume in depth order:
  /// slicing draws each one's triangles between the two slices they lie between (cut there
  /// exactly, per fragment), so that back to front they land in order (within a slab in
  /// the order of their triangles); ray casting gathers their fragments into a list per
  /// pixel in one pass and composites the nearest kMaxTranslucentLayers where the ray
  /// reaches them. Throws
  /// RendererError before any GL call, and so before the render target is (re)allocated,
  /// for what check_view() refuses (size out of range, degenerate camera, bad clip plane,
  /// ...), for an eye check_sample_range() refuses, and for a volume or mesh the view needs
  /// and lacks (subsets for the animation, arrival times for texture clipping, the aux
  /// volume of aux_range's or fusion's slot; stencil clipping without slicing or without
  /// `clip_mesh`; translucent meshes with stencil clipping). Throws RendererError too when
  /// the target cannot be allocated, and for a GL error: after the read-back, or, with
  /// translucent meshes in ray casting, at their fragment lists (naming the opaque meshes
  /// for an error before them). check_camera_for_volume() is not applied. `clip_mesh`
  /// is the closed mesh of stencil clipping (view.geometry_clip with kStencil); it is drawn
  /// into the stencil buffer only.
  [[nodiscard]] Image render(const GpuVolume& vol, const ViewState& view, std::span<const GpuMesh* const> meshes = {},
                             const GpuMesh* clip_mesh = nullptr);

  [[nodiscard]] const RendererOptions& options() const { return opt_; }
  [[nodiscard]] const FrameStats& last_stats() const { return stats_; }
  /// Whether tables are read by texelFetch (RendererOptions::table_fetch, resolved).
  [[nodiscard]] bool texel_table_fetch() const { return texel_tables_; }
  /// The size of the render target allocated now, pixels ({0, 0} before the first frame).
  [[nodiscard]] glm::ivec2 target_size() const { return {target_w_, target_h_}; }

 private:
  void ensure_target(int width, int height, bool half_float);
  // Everything of upload() but the volume's texture: the size check, bricks, occupancy.
  GpuVolume prepare_volume(const flow::ByteVolume& vol, const flow::Placement& placement);
  // The program of one shader variant: its method and the features it compiles in (the
  // shaders' VLIC_* defines), named at a call: program({.method = ..., .clip = true}).
  struct Variant {
    RenderMethod method = RenderMethod::kSlicing;
    bool clip = false;       // clip planes
    bool skip = false;       // empty-space skipping (ray casting)
    bool depth = false;      // rays end at the opaque meshes' depth (ray casting)
    bool masked = false;     // the LIC has 0 voxels (GpuVolume::masked)
    bool aux_range = false;  // ViewState::aux_range
    bool fusion = false;     // ViewState::fusion_lut
    bool anim = false;       // the colour-table animation
    bool tau = false;        // texture clipping by arrival time
    bool solid = false;      // texture clipping by a clip solid
    bool packed = false;     // reads the packed RGBA8 volume
    // Slicing with a perspective camera: opacity corrected per pixel for the longer
    // distance between slices along an off-axis ray.
    bool offaxis = false;
    // u_aux is the aux volume of aux_range, else of fusion; with fusion_aux, fusion reads
    // another one, u_fusion_aux.
    bool aux_masked = false;         // u_aux has undefined voxels
    bool pairs = false;              // rays read the LIC's z-pairs
    bool aux_pairs = false;          // rays read u_aux's z-pairs
    bool layers = false;             // rays composite the translucent meshes' fragment lists
    bool fusion_aux = false;         // fusion reads an aux volume other than aux_range's
    bool fusion_aux_masked = false;  // ... which has undefined voxels
    bool fusion_aux_pairs = false;   // rays read its z-pairs
    [[nodiscard]] int key() const;
  };
  // The variant of `method` for what `view` asks of `vol` (clip planes, the volume's form,
  // the aux volume, animation, time window); each method adds the fields only it decides.
  static Variant frame_variant(RenderMethod method, const GpuVolume& vol, const ViewState& view);
  // The aux volumes a frame reads: `first` (texture unit 4) is aux_range's, else fusion's;
  // `fusion` (unit 9) is fusion's where it reads another slot than aux_range. Null where
  // the frame reads none.
  struct AuxUse {
    const GpuAux* first = nullptr;
    const GpuAux* fusion = nullptr;
  };
  static AuxUse aux_use(const GpuVolume& vol, const ViewState& view);
  const GlProgram& program(const Variant& v);
  // The opaque meshes of `meshes` (translucent ones are skipped).
  void draw_meshes(std::span<const GpuMesh* const> meshes, const ViewState& view, const FrameMatrices& m);
  // The mesh program's state for `mesh`: lighting, opacity, arrow scale, clip planes.
  void set_mesh_uniforms(const GlProgram& p, const GpuMesh& mesh, const ViewState& view);
  // Draws `translucent` once into per-pixel fragment lists (list_heads_, list_nodes_: the
  // fragments in front of the opaque depth, shaded), growing the node buffer and drawing
  // again when they do not fit; returns the number of fragments listed.
  long list_fragments(std::span<const GpuMesh* const> translucent, const ViewState& view, const FrameMatrices& m);
  void draw_slices(const GpuVolume& vol, const ViewState& view, const FrameMatrices& m, const VoxelBox* box, bool depth,
                   const GpuMesh* clip_mesh, std::span<const GpuMesh* const> translucent);
  // What the slices of one frame are drawn with (slicing.cpp).
  struct SlicePass;
  // The slices clipped by the closed mesh's stencil parity (paper §7), slice by slice.
  void draw_stencilled_slices(const SlicePass& pass, const GpuMesh& mesh, bool keep_inside);
  // The slices with the translucent meshes' triangles between them, slab by slab.
  void draw_translucent_slices(const SlicePass& pass, std::span<const GpuMesh* const> translucent);
  // The mesh's triangles sorted into the slabs between `planes`, uploaded as its indices.
  SlabBins upload_slab_bins(const SlicePass& pass, const GpuMesh& mesh, const std::vector<float>& planes);
  void set_animation(const GlProgram& p, const GpuVolume& vol, const ViewState& view);
  // box: with skipping, the occupied bricks' voxel box (rays run only through it); null without.
  // layers: the translucent meshes' fragment lists (list_fragments) are composited along
  // the rays; extra: a screen rectangle rays must cover beside the box's (the lists'), or none.
  void draw_rays(const GpuVolume& vol, const ViewState& view, const FrameMatrices& m, const VoxelBox* box, bool depth,
                 bool layers = false, const glm::ivec4* extra = nullptr);

  RendererOptions opt_;
  std::map<int, GlProgram> programs_;
  GlVertexArray vao_{NoCreate};
  GlVertexArray empty_vao_{NoCreate};
  GlBuffer vbo_{NoCreate};
  GlTexture lut_{NoCreate};
  GlTexture fusion_lut_{NoCreate};
  GlFramebuffer fbo_{NoCreate};
  GlRenderbuffer color_{NoCreate};
  GlTexture depth_{NoCreate};
  GlProgram mesh_program_{NoCreate};
  GlProgram stencil_program_{NoCreate};
  GlProgram list_program_{NoCreate};
  // Translucent fragments in per-pixel linked lists, made on first use: the head of each
  // pixel's list (R32UI at the target's size, ~0u: empty), the nodes (uvec4: next,
  // premultiplied RGBA8, depth, 0) and their counters (an atomic counter buffer: nodes
  // taken, fragments dropped for want of one).
  GlTexture list_heads_{NoCreate};
  GlBuffer list_nodes_{NoCreate};
  GlBuffer list_counter_{NoCreate};
  std::size_t list_capacity_ = 0;  // nodes
  int heads_w_ = 0;
  int heads_h_ = 0;
  GlBuffer translucent_indices_{NoCreate};  // translucent meshes' triangles by slab, per frame
  std::size_t translucent_capacity_ = 0;
  GlBuffer slab_indices_{NoCreate};  // the clip mesh's triangles sorted into slabs, per frame
  std::size_t slab_capacity_ = 0;
  GlTexture anim_lut_{NoCreate};
  // TableFetch::kTexel: row 0 the base table, row r >= 1 segment r - 1 of the animation
  // table at 256 entries (entry i: the segment's interpolation at LIC value i / 255).
  GlTexture anim_texel_lut_{NoCreate};
  GlSampler ray_sampler_{NoCreate};  // trilinear, RendererOptions::ray_volume_wrap
  bool texel_tables_ = false;
  int target_w_ = 0;
  int target_h_ = 0;
  bool target_half_ = false;
  std::size_t vbo_capacity_ = 0;
  FrameStats stats_;
};

/// Throws RendererError (naming the field, for most) when `view` is invalid on its own:
/// size against opt.max_image_size, camera, spacing, method, clip planes, aux range,
/// animation bits, time window, background. What depends on the volume is checked by
/// render(), check_sample_range() and check_camera_for_volume().
void check_view(const ViewState& view, const RendererOptions& opt);

/// Throws RendererError when the eye is 1e7 or more sample steps (slice_spacing_voxels
/// times the smallest voxel side) from the volume's centre (the GPU counts steps in float).
void check_sample_range(const ViewState& view, const flow::Placement& placement, const flow::Dims& dims);

/// Throws RendererError naming the camera field when `view`'s camera cannot resolve the
/// volume `dims` at `placement` in single precision: check_sample_range; the eye farther
/// than 1e6 box diagonals from the target; a perspective field of view below 1e-3 degrees;
/// an orthographic height outside [1e-6, 1e6] box diagonals; or frame matrices that are not
/// finite and invertible. A server checks a view with it when the view is set, so that a
/// session keeps its last good view instead of failing every frame after.
void check_camera_for_volume(const ViewState& view, const flow::Placement& placement, const flow::Dims& dims);

}  // namespace vlic::renderer
