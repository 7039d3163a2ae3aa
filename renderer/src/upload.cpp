// VolumeRenderer's uploads: volumes as textures (with the ray caster's z-pairs), meshes
// as buffers.
#include "vlic/renderer/renderer.h"

#include "gl_util.h"
#include "vlic/renderer/internal/frame.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace vlic::renderer {

namespace {
// A 3D texture of `dims` from tightly packed texels, clamped at the faces. With
// `may_fail`, a GL without memory for it gives a null texture instead of an error.
GlTexture volume_texture(const flow::Dims& d, GLenum internal, GLenum format, GLenum type, const void* data,
                         bool linear, const char* what, bool may_fail = false) {
  GlTexture t = GlTexture::create(GL_TEXTURE_3D);
  const GLuint id = t.id();
  glTextureStorage3D(id, 1, internal, d.x, d.y, d.z);
  if (may_fail && glGetError() == GL_OUT_OF_MEMORY) return GlTexture{NoCreate};
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTextureSubImage3D(id, 0, 0, 0, 0, d.x, d.y, d.z, format, type, data);
  const GLint filter = linear ? GL_LINEAR : GL_NEAREST;
  glTextureParameteri(id, GL_TEXTURE_MIN_FILTER, filter);
  glTextureParameteri(id, GL_TEXTURE_MAG_FILTER, filter);
  for (GLenum w : {GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R})
    glTextureParameteri(id, w, GL_CLAMP_TO_EDGE);
  check_gl(what);
  return t;
}
}  // namespace

GpuVolume VolumeRenderer::prepare_volume(const flow::ByteVolume& vol, const flow::Placement& placement) {
  GLint max3d = 0;
  glGetIntegerv(GL_MAX_3D_TEXTURE_SIZE, &max3d);
  const flow::Dims d = vol.dims();
  if (d.x > max3d || d.y > max3d || d.z > max3d) {
    throw RendererError("volume of " + std::to_string(d.x) + "x" + std::to_string(d.y) + "x" + std::to_string(d.z) +
                        " voxels exceeds this GL's 3D texture limit of " + std::to_string(max3d) + " per axis");
  }
  GpuVolume g;
  g.dims = vol.dims();
  g.placement = placement;
  g.masked = std::find(vol.values().begin(), vol.values().end(), std::uint8_t{0}) != vol.values().end();
  g.bricks = make_brick_grid(vol);
  g.occupancy = GlTexture::create(GL_TEXTURE_3D);
  const GLuint id = g.occupancy.id();
  glTextureStorage3D(id, 1, GL_R8UI, g.bricks.dims.x, g.bricks.dims.y, g.bricks.dims.z);
  glTextureParameteri(id, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTextureParameteri(id, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  check_gl("volume upload");
  return g;
}

namespace {

// A byte volume as a trilinear 3D texture: R8, or with `masked` (byte 0 outside) RG8 with
// the mask in G, so that a sample's R / G is the mean of the inside voxels only.
GlTexture byte_volume_texture(const flow::ByteVolume& vol, bool masked, const char* what, bool may_fail = false) {
  if (!masked) return volume_texture(vol.dims(), GL_R8, GL_RED, GL_UNSIGNED_BYTE, vol.data(), true, what, may_fail);
  std::vector<std::uint8_t> rg(vol.values().size() * 2);
  for (std::size_t i = 0; i < vol.values().size(); ++i) {
    rg[2 * i] = vol.values()[i];
    rg[2 * i + 1] = vol.values()[i] ? 255 : 0;
  }
  return volume_texture(vol.dims(), GL_RG8, GL_RG, GL_UNSIGNED_BYTE, rg.data(), true, what, may_fail);
}

// The z-pairs of a byte volume (RayVolumeLayout::kZPairs) as an RG8 2D array texture:
// texel (x, y, z) holds voxel (x, y, z), then (x, y, z + 1), the last layer its own twice.
// Null where the volume exceeds this GL's 2D array limits or the GL has no memory for
// the copy: the ray caster then reads the 3D texture.
GlTexture z_pair_texture(const flow::ByteVolume& vol) {
  const flow::Dims d = vol.dims();
  GLint max2d = 0, layers = 0;
  glGetIntegerv(GL_MAX_TEXTURE_SIZE, &max2d);
  glGetIntegerv(GL_MAX_ARRAY_TEXTURE_LAYERS, &layers);
  if (d.x > max2d || d.y > max2d || d.z > layers) return GlTexture{NoCreate};
  const std::size_t layer = static_cast<std::size_t>(d.x) * d.y;
  const std::span<const std::uint8_t> v = vol.values();
  std::vector<std::uint8_t> texels(v.size() * 2);
  for (std::size_t i = 0; i < v.size(); ++i) {
    texels[2 * i] = v[i];
    texels[2 * i + 1] = i + layer < v.size() ? v[i + layer] : v[i];
  }
  GlTexture t = GlTexture::create(GL_TEXTURE_2D_ARRAY);
  const GLuint id = t.id();
  glTextureStorage3D(id, 1, GL_RG8, d.x, d.y, d.z);  // the 3D upload before it left no error
  if (glGetError() == GL_OUT_OF_MEMORY) return GlTexture{NoCreate};
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTextureSubImage3D(id, 0, 0, 0, 0, d.x, d.y, d.z, GL_RG, GL_UNSIGNED_BYTE, texels.data());
  glTextureParameteri(id, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTextureParameteri(id, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  for (GLenum w : {GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T}) glTextureParameteri(id, w, GL_CLAMP_TO_EDGE);
  check_gl("volume upload (z-pairs)");
  return t;
}

}  // namespace

GpuVolume VolumeRenderer::upload(const flow::ByteVolume& vol, const flow::Placement& placement) {
  GpuVolume g = prepare_volume(vol, placement);
  g.texture = byte_volume_texture(vol, g.masked, "volume upload");
  // Masked volumes stay 3D: their pairs (RGBA8) measured 4% slower than the 3D RG8
  // texture, four channels filtered instead of two (docs/design.md).
  if (opt_.ray_volume_layout == RayVolumeLayout::kZPairs && !g.masked) g.ray_pairs = z_pair_texture(vol);
  return g;
}

void VolumeRenderer::upload_aux(GpuVolume& vol, const flow::ByteVolume& aux, bool zero_undefined, int slot) {
  if (slot < 0 || slot >= kMaxAuxVolumes) {
    throw RendererError("aux volume: slot " + std::to_string(slot) + " is outside [0, " +
                        std::to_string(kMaxAuxVolumes) + ")");
  }
  if (!(aux.dims() == vol.dims)) throw RendererError("aux volume: its size differs from the volume's");
  // Everything is made before any of it replaces the slot's old volume: a failure leaves that whole.
  GpuAux a;
  a.texture = byte_volume_texture(aux, zero_undefined, "aux volume upload");
  if (opt_.ray_volume_layout == RayVolumeLayout::kZPairs && !zero_undefined) a.pairs = z_pair_texture(aux);
  a.bricks = make_brick_grid(aux, vol.bricks.brick);
  a.masked = zero_undefined;
  if (vol.aux.size() <= static_cast<std::size_t>(slot)) vol.aux.resize(static_cast<std::size_t>(slot) + 1);
  vol.aux[static_cast<std::size_t>(slot)] = std::move(a);
}

void VolumeRenderer::upload_solid(GpuVolume& vol, const flow::ByteVolume& solid, int slot) {
  if (slot < 0 || slot >= kMaxSolids) {
    throw RendererError("clip solid: slot " + std::to_string(slot) + " is outside [0, " + std::to_string(kMaxSolids) +
                        ")");
  }
  if (!(solid.dims() == vol.dims)) throw RendererError("clip solid: its size differs from the volume's");
  GpuVolume::GpuSolid s;
  s.texture = volume_texture(vol.dims, GL_R8, GL_RED, GL_UNSIGNED_BYTE, solid.data(), true, "clip solid upload");
  s.bricks = make_brick_grid(solid, vol.bricks.brick);
  if (vol.solids.size() <= static_cast<std::size_t>(slot)) vol.solids.resize(static_cast<std::size_t>(slot) + 1);
  vol.solids[static_cast<std::size_t>(slot)] = std::move(s);
}

void VolumeRenderer::upload_subsets(GpuVolume& vol, const flow::ByteVolume& subsets) {
  if (!(subsets.dims() == vol.dims)) throw RendererError("subset volume: its size differs from the volume's");
  // R8 read with GL_NEAREST (the nearest voxel's index exactly): llvmpipe samples it on its
  // fast 8-bit path, faster than an integer texture's texelFetch.
  vol.subsets =
      volume_texture(vol.dims, GL_R8, GL_RED, GL_UNSIGNED_BYTE, subsets.data(), false, "subset volume upload");
}

void VolumeRenderer::upload_arrival(GpuVolume& vol, const flow::ScalarVolume& tau, double tau_max) {
  if (!(tau.dims() == vol.dims)) throw RendererError("arrival-time volume: its size differs from the volume's");
  if (!(std::isfinite(tau_max) && tau_max > 0.0)) throw RendererError("arrival-time volume: tau_max must be positive");
  std::vector<std::uint16_t> rg(tau.values().size() * 2, 0);
  for (std::size_t i = 0; i < tau.values().size(); ++i) {
    const double t = tau.values()[i];
    if (!(t >= 0.0 && t <= tau_max)) continue;  // not reached, NaN: outside, mask 0
    rg[2 * i] = static_cast<std::uint16_t>(std::lround(t / tau_max * 65535.0));
    rg[2 * i + 1] = 65535;
  }
  vol.arrival =
      volume_texture(vol.dims, GL_RG16, GL_RG, GL_UNSIGNED_SHORT, rg.data(), true, "arrival-time volume upload");
  vol.tau_max = tau_max;
  vol.arrival_bricks = make_brick_grid(arrival_bytes(tau, tau_max), vol.bricks.brick);
}

namespace {

// Interleaved texels (4 bytes each) whose byte `value` is defined only where byte `mask` is
// set (tau where the seed's trace arrives): each unset voxel beside a set one (26
// neighbours) takes the mean of those set neighbours' values. A trilinear sample then reads
// set values and copies of them in every cell that has a set corner (each corner of such a
// cell neighbours that corner), so the shader uses the value as sampled where the sampled
// mask is at least 1/2, without dividing by the mask; a copy differs from the exact value
// there by at most the value's change over one voxel.
void extend_into_unset(std::vector<std::uint8_t>& texels, const flow::Dims& d, int value, int mask) {
  const std::size_t n = static_cast<std::size_t>(d.x) * d.y * d.z;
  std::vector<std::uint16_t> sum(n, 0);  // at most 27 * 255
  std::vector<std::uint8_t> count(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    if (texels[4 * i + mask]) {
      sum[i] = texels[4 * i + value];
      count[i] = 1;
    }
  }
  // A box of 3 voxels along each axis in turn: 27 neighbours in all.
  const std::size_t stride[3] = {1, static_cast<std::size_t>(d.x), static_cast<std::size_t>(d.x) * d.y};
  const int len[3] = {d.x, d.y, d.z};
  std::vector<std::uint16_t> ls;
  std::vector<std::uint8_t> lc;
  for (int a = 0; a < 3; ++a) {
    ls.resize(static_cast<std::size_t>(len[a]));
    lc.resize(static_cast<std::size_t>(len[a]));
    const std::size_t lines = n / static_cast<std::size_t>(len[a]);
    for (std::size_t l = 0; l < lines; ++l) {
      // Line l's first voxel: every voxel whose coordinate along axis a is 0.
      const std::size_t inner = l % stride[a], outer = l / stride[a];
      const std::size_t first = outer * stride[a] * static_cast<std::size_t>(len[a]) + inner;
      for (int j = 0; j < len[a]; ++j) {
        ls[static_cast<std::size_t>(j)] = sum[first + j * stride[a]];
        lc[static_cast<std::size_t>(j)] = count[first + j * stride[a]];
      }
      for (int j = 0; j < len[a]; ++j) {
        std::uint16_t s = ls[static_cast<std::size_t>(j)];
        std::uint8_t c = lc[static_cast<std::size_t>(j)];
        if (j > 0) s = static_cast<std::uint16_t>(s + ls[j - 1u]), c = static_cast<std::uint8_t>(c + lc[j - 1u]);
        if (j + 1 < len[a])
          s = static_cast<std::uint16_t>(s + ls[j + 1u]), c = static_cast<std::uint8_t>(c + lc[j + 1u]);
        sum[first + j * stride[a]] = s;
        count[first + j * stride[a]] = c;
      }
    }
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!texels[4 * i + mask] && count[i]) {
      texels[4 * i + value] = static_cast<std::uint8_t>((sum[i] + count[i] / 2) / count[i]);
    }
  }
}

}  // namespace

GpuVolume VolumeRenderer::upload_packed(const flow::ByteVolume& lic, const flow::Placement& placement,
                                        const flow::ScalarVolume& tau, double tau_max, double dt) {
  if (!(tau.dims() == lic.dims())) throw RendererError("arrival-time volume: its size differs from the volume's");
  if (!(std::isfinite(tau_max) && tau_max > 0.0)) throw RendererError("arrival-time volume: tau_max must be positive");
  if (!(std::isfinite(dt) && dt > 0.0 && dt <= tau_max))
    throw RendererError("time surfaces: dt must be in (0, tau_max]");
  GpuVolume g = prepare_volume(lic, placement);
  std::vector<std::uint8_t> texels(lic.values().size() * 4);
  for (std::size_t i = 0; i < lic.values().size(); ++i) {
    const std::uint8_t v = lic.values()[i];
    const double t = tau.values()[i];
    const bool reached = t >= 0.0 && t <= tau_max;
    texels[4 * i] = v;
    texels[4 * i + 1] = g.masked ? (v ? 255 : 0) : 255;
    texels[4 * i + 2] = reached ? static_cast<std::uint8_t>(std::lround(t / tau_max * 255.0)) : 0;
    texels[4 * i + 3] = reached ? 255 : 0;
  }
  extend_into_unset(texels, g.dims, 2, 3);
  g.texture = volume_texture(g.dims, GL_RGBA8, GL_RGBA, GL_UNSIGNED_BYTE, texels.data(), true, "packed volume upload");
  g.packed = true;
  // Frames without animation or time window read the LIC alone, as from upload(): the
  // RGBA8 fetch cost the slicer 8-13% and kept the ray caster off its z-pairs. Without GL
  // memory for the copy, every frame reads the packed texture.
  g.unpacked = byte_volume_texture(lic, g.masked, "volume upload", /*may_fail=*/true);
  if (g.unpacked && opt_.ray_volume_layout == RayVolumeLayout::kZPairs && !g.masked) g.ray_pairs = z_pair_texture(lic);
  g.tau_max = tau_max;
  g.time_dt = dt;
  g.arrival_bricks = make_brick_grid(arrival_bytes(tau, tau_max), g.bricks.brick);
  return g;
}

GpuMesh VolumeRenderer::upload_mesh(std::span<const MeshVertex> vertices, std::span<const std::uint32_t> indices,
                                    bool lit, bool clipped, float opacity) {
  if (indices.size() % 3 != 0) throw RendererError("mesh: the index count is not a multiple of 3");
  if (!(opacity > 0.0f && opacity <= 1.0f)) {
    throw RendererError("mesh: opacity " + std::to_string(opacity) + " is outside (0, 1]");
  }
  if (indices.size() > static_cast<std::size_t>(INT32_MAX)) throw RendererError("mesh: too many indices");
  for (const std::uint32_t i : indices) {
    if (i >= vertices.size()) {
      throw RendererError("mesh: index " + std::to_string(i) + " is out of range (" + std::to_string(vertices.size()) +
                          " vertices)");
    }
  }
  GpuMesh g;
  g.clipped = clipped;
  g.lo = glm::dvec3(INFINITY);
  g.hi = glm::dvec3(-INFINITY);
  for (const MeshVertex& v : vertices) {
    if (!finite3(glm::dvec3(v.position)) || !finite3(glm::dvec3(v.normal)) || !finite3(glm::dvec3(v.color))) {
      throw RendererError("mesh: a vertex is not finite");
    }
    g.lo = glm::min(g.lo, glm::dvec3(v.position));
    g.hi = glm::max(g.hi, glm::dvec3(v.position));
  }
  if (vertices.empty()) g.lo = g.hi = glm::dvec3(0.0);
  g.lit = lit;
  g.opacity = opacity;
  g.cpu_positions.reserve(vertices.size());
  for (const MeshVertex& v : vertices) g.cpu_positions.push_back(v.position);
  g.cpu_indices.assign(indices.begin(), indices.end());
  g.index_count = static_cast<std::int32_t>(indices.size());
  g.vertices = GlBuffer::create();
  glNamedBufferData(g.vertices.id(), static_cast<GLsizeiptr>(std::max<std::size_t>(1, vertices.size_bytes())),
                    vertices.data(), GL_STATIC_DRAW);
  g.indices = GlBuffer::create();
  glNamedBufferData(g.indices.id(), static_cast<GLsizeiptr>(std::max<std::size_t>(1, indices.size_bytes())),
                    indices.data(), GL_STATIC_DRAW);
  g.vao = GlVertexArray::create();
  const GLuint id = g.vao.id();
  glVertexArrayVertexBuffer(id, 0, g.vertices.id(), 0, sizeof(MeshVertex));
  glVertexArrayElementBuffer(id, g.indices.id());
  const GLuint offsets[3] = {offsetof(MeshVertex, position), offsetof(MeshVertex, normal), offsetof(MeshVertex, color)};
  for (GLuint a = 0; a < 3; ++a) {
    glEnableVertexArrayAttrib(id, a);
    glVertexArrayAttribFormat(id, a, 3, GL_FLOAT, GL_FALSE, offsets[a]);
    glVertexArrayAttribBinding(id, a, 0);
  }
  check_gl("mesh upload");
  return g;
}

GpuMesh VolumeRenderer::upload_arrows(const ArrowMesh& mesh) {
  if (mesh.anchors.size() != mesh.vertices.size()) {
    throw RendererError("arrow plot: " + std::to_string(mesh.anchors.size()) + " anchors for " +
                        std::to_string(mesh.vertices.size()) + " vertices");
  }
  for (const glm::vec3& a : mesh.anchors) {
    if (!finite3(glm::dvec3(a))) throw RendererError("arrow plot: an anchor is not finite");
  }
  GpuMesh g = upload_mesh(mesh.vertices, mesh.indices, /*lit=*/true, /*clipped=*/false);
  g.anchors = GlBuffer::create();
  glNamedBufferData(g.anchors.id(),
                    static_cast<GLsizeiptr>(std::max<std::size_t>(1, mesh.anchors.size() * sizeof(glm::vec3))),
                    mesh.anchors.data(), GL_STATIC_DRAW);
  const GLuint id = g.vao.id();
  glVertexArrayVertexBuffer(id, 1, g.anchors.id(), 0, sizeof(glm::vec3));
  glEnableVertexArrayAttrib(id, 3);
  glVertexArrayAttribFormat(id, 3, 3, GL_FLOAT, GL_FALSE, 0);
  glVertexArrayAttribBinding(id, 3, 1);
  check_gl("arrow plot upload");
  return g;
}

GpuMesh VolumeRenderer::upload_clip_mesh(std::span<const glm::vec3> positions, std::span<const std::uint32_t> indices) {
  std::vector<MeshVertex> v(positions.size());
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = {positions[i], {0.0f, 0.0f, 1.0f}, {1.0f, 1.0f, 1.0f}};
  return upload_mesh(v, indices, false, false);
}

std::vector<std::pair<std::string, std::uint64_t>> gpu_bytes(const GpuVolume& vol) {
  const std::uint64_t n = vol.dims.count();
  std::vector<std::pair<std::string, std::uint64_t>> out;
  auto add = [&out](const char* part, std::uint64_t bytes) {
    if (bytes > 0) out.emplace_back(part, bytes);
  };
  const std::uint64_t lic_texel = vol.masked ? 2 : 1;  // R8, or RG8 with the mask
  add("volume", vol.texture ? n * (vol.packed ? 4 : lic_texel) : 0);
  add("unpacked", vol.unpacked ? n * lic_texel : 0);
  add("ray_pairs", vol.ray_pairs ? 2 * n : 0);
  add("time", (vol.subsets ? n : 0) + (vol.arrival ? 4 * n : 0));
  std::uint64_t scalars = 0;
  for (const GpuAux& a : vol.aux) scalars += (a.texture ? n * (a.masked ? 2 : 1) : 0) + (a.pairs ? 2 * n : 0);
  add("scalars", scalars);
  std::uint64_t solids = 0;
  for (const GpuVolume::GpuSolid& s : vol.solids) solids += s.texture ? n : 0;
  add("solids", solids);
  add("bricks", vol.occupancy ? vol.bricks.dims.count() : 0);
  return out;
}

}  // namespace vlic::renderer
