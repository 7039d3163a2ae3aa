// The OpenVDB adapter for vector fields. OpenVDB's exceptions are caught here.
#include "vlic/flow/field.h"
#include "vlic/scene/field_source.h"
#include "vlic/scene/internal/vdb_io.h"

#include <openvdb/openvdb.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <limits>

namespace vlic::scene {

namespace {

[[noreturn]] void fail(const SceneDesc& s, const std::string& what) {
  throw SceneError(s.field.file.string() + ": " + what);
}

bool undefined(double x, const std::optional<double>& u) {
  if (!std::isfinite(x)) return true;
  return u && std::abs(x - *u) <= 1e-6 * std::abs(*u);
}

// Calls fn(acc, i, j, k, ip) for every voxel of the dense grid, in parallel over z
// slabs (one accessor per task), with ip the voxel's centre in `grid`'s index space.
template <class GridT, class Fn>
void for_each_dense_voxel(const GridT& grid, const FieldSource& out, Fn&& fn) {
  const flow::Dims d = out.field.dims();
  const auto& xf = grid.transform();
  tbb::parallel_for(tbb::blocked_range<int>(0, d.z), [&](const tbb::blocked_range<int>& r) {
    auto acc = grid.getConstAccessor();
    for (int k = r.begin(); k != r.end(); ++k)
      for (int j = 0; j < d.y; ++j)
        for (int i = 0; i < d.x; ++i) {
          const glm::dvec3 w = out.placement.origin + (glm::dvec3(i, j, k) + 0.5) * out.placement.spacing;
          fn(acc, i, j, k, xf.worldToIndex(openvdb::Vec3d(w.x, w.y, w.z)));
        }
  });
}

// Calls visit(coord, weight) for the trilinear corners of index-space point `ip` that
// carry weight: a corner with no weight must not poison the sample with its value.
template <class Visit>
void for_each_corner(const openvdb::Vec3d& ip, Visit&& visit) {
  const openvdb::Coord c0(static_cast<int>(std::floor(ip.x())), static_cast<int>(std::floor(ip.y())),
                          static_cast<int>(std::floor(ip.z())));
  const double tx = ip.x() - c0.x(), ty = ip.y() - c0.y(), tz = ip.z() - c0.z();
  for (int corner = 0; corner < 8; ++corner) {
    const int a = corner & 1, b = (corner >> 1) & 1, c = (corner >> 2) & 1;
    const double wgt = (a ? tx : 1 - tx) * (b ? ty : 1 - ty) * (c ? tz : 1 - tz);
    if (wgt > 1e-12) visit(c0.offsetBy(a, b, c), wgt);
  }
}

// Resamples the vector grid; a voxel touching an undefined value is masked and zeroed.
template <class GridT>
void resample_vector(const GridT& grid, const SceneDesc& s, FieldSource& out) {
  for_each_dense_voxel(grid, out, [&](auto& acc, int i, int j, int k, const openvdb::Vec3d& ip) {
    glm::dvec3 v(0.0);
    bool ok = true;
    for_each_corner(ip, [&](const openvdb::Coord& c, double wgt) {
      const auto val = acc.getValue(c);
      for (int q = 0; q < 3; ++q) ok = ok && !undefined(double(val[q]), s.field.undefined_value);
      v += wgt * glm::dvec3(val[0], val[1], val[2]);
    });
    const std::size_t o = out.field.index(i, j, k);
    out.field.values()[o] = ok ? glm::vec3(v) : glm::vec3(0.0f);
    if (!ok) out.mask->values()[o] = 0;
  });
}

// `grid` resampled trilinearly onto the dense grid of `out`. A voxel whose interpolation
// touches an undefined value (non-finite, or the scene's `undefined_value`) is NaN, as the
// vector field's are masked: blended in, a fill value such as -2.56e33 would reach its
// neighbours and stretch the aux volume's range over it (the VOI's range_mask drops NaN,
// the aux volume maps it to 0 and leaves it out of its range).
flow::ScalarVolume resample_scalar(const openvdb::FloatGrid& grid, const SceneDesc& s, const FieldSource& out) {
  flow::ScalarVolume r(out.field.dims());
  for_each_dense_voxel(grid, out, [&](auto& acc, int i, int j, int k, const openvdb::Vec3d& ip) {
    double v = 0.0;
    bool ok = true;
    for_each_corner(ip, [&](const openvdb::Coord& c, double wgt) {
      const double val = acc.getValue(c);
      ok = ok && !undefined(val, s.field.undefined_value);
      v += wgt * val;
    });
    r.at(i, j, k) = ok ? static_cast<float>(v) : std::numeric_limits<float>::quiet_NaN();
  });
  return r;
}

void resample_mask(const openvdb::FloatGrid& grid, FieldSource& out) {
  for_each_dense_voxel(grid, out, [&](auto& acc, int i, int j, int k, const openvdb::Vec3d& ip) {
    // Nearest voxel: a mask is a label, not a quantity to interpolate.
    const openvdb::Coord c(static_cast<int>(std::lround(ip.x())), static_cast<int>(std::lround(ip.y())),
                           static_cast<int>(std::lround(ip.z())));
    if (!(acc.getValue(c) > 0.5f)) out.mask->at(i, j, k) = 0;
  });
}

// The float grid `name` of the file (nullptr when `name` is empty); `what` names the
// scene key in errors.
openvdb::FloatGrid::Ptr float_grid(const SceneDesc& s, const openvdb::GridPtrVec& grids, const std::string& name,
                                   const char* what) {
  if (name.empty()) return nullptr;
  const auto g = internal::find_grid(grids, name);
  if (!g) fail(s, "no grid named \"" + name + "\" (" + what + "; grids: " + internal::grid_names(grids) + ")");
  auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
  if (!f) fail(s, std::string(what) + " grid \"" + name + "\" is " + g->valueType() + ", expected float");
  return f;
}

FieldSource load_vdb(const SceneDesc& s, bool with_scalar, const ScalarSink& sink) {
  openvdb::initialize();
  std::error_code ec;
  if (!std::filesystem::exists(s.field.file, ec)) fail(s, "no such file");
  FieldSource out;
  try {
    const auto grids = internal::read_vdb_file(s.field.file, kMaxFieldFileBytes);
    const openvdb::GridBase::Ptr base = internal::find_grid(*grids, s.field.grid);
    if (!base) fail(s, "no grid named \"" + s.field.grid + "\" (grids: " + internal::grid_names(*grids) + ")");
    // The type before anything of the resolution's size is allocated.
    const bool vec3 = openvdb::gridPtrCast<openvdb::Vec3SGrid>(base) || openvdb::gridPtrCast<openvdb::Vec3DGrid>(base);
    if (!vec3) fail(s, "grid \"" + s.field.grid + "\" is " + base->valueType() + ", expected vec3s or vec3d");
    if (base->activeVoxelCount() > flow::kMaxTotalVoxels) {
      fail(s, "grid \"" + s.field.grid + "\" has " + std::to_string(base->activeVoxelCount()) +
                  " active voxels, over the limit");
    }
    const openvdb::FloatGrid::Ptr voi = float_grid(s, *grids, s.field.voi_grid, "voi_grid");
    const openvdb::FloatGrid::Ptr scalar =
        float_grid(s, *grids, s.voi.scalar == "speed" ? std::string() : s.voi.scalar, "voi.scalar");
    // Checked even where they are not resampled: a bake fails on a wrong name, not a later load.
    std::vector<openvdb::FloatGrid::Ptr> shown;
    for (const std::string& name : s.field.scalar_grids) shown.push_back(float_grid(s, *grids, name, "scalar_grid"));

    const openvdb::CoordBBox bb = base->evalActiveVoxelBoundingBox();
    if (bb.empty()) fail(s, "grid \"" + s.field.grid + "\" has no active voxels");
    if (s.box_given) {
      out.placement = s.placement();
    } else {
      // The active voxel-edge box, taken through the grid's transform.
      const auto& xf = base->transform();
      const openvdb::Vec3d lo = xf.indexToWorld(bb.min().asVec3d() - openvdb::Vec3d(0.5));
      const openvdb::Vec3d hi = xf.indexToWorld(bb.max().asVec3d() + openvdb::Vec3d(0.5));
      const glm::dvec3 l(std::min(lo.x(), hi.x()), std::min(lo.y(), hi.y()), std::min(lo.z(), hi.z()));
      const glm::dvec3 h(std::max(lo.x(), hi.x()), std::max(lo.y(), hi.y()), std::max(lo.z(), hi.z()));
      out.placement = {l, (h - l) / glm::dvec3(s.resolution.vec())};
    }
    const glm::dvec3 sp = out.placement.spacing;
    if (!(sp.x > 0 && sp.y > 0 && sp.z > 0 && std::isfinite(sp.x + sp.y + sp.z))) {
      fail(s, "degenerate transform or bounding box");
    }
    out.field = flow::VectorVolume(s.resolution);
    out.mask = flow::ByteVolume(s.resolution, 1);
    if (auto g = openvdb::gridPtrCast<openvdb::Vec3SGrid>(base)) {
      resample_vector(*g, s, out);
    } else {
      resample_vector(*openvdb::gridPtrCast<openvdb::Vec3DGrid>(base), s, out);
    }
    if (voi) resample_mask(*voi, out);
    if (scalar) out.voi_scalar = resample_scalar(*scalar, s, out);
    for (std::size_t g = 0; with_scalar && g < shown.size(); ++g) {
      flow::ScalarVolume values = resample_scalar(*shown[g], s, out);
      if (sink) {
        sink(s.field.scalar_grids[g], std::move(values));
      } else {
        out.scalars.emplace_back(s.field.scalar_grids[g], std::move(values));
      }
    }
  } catch (const openvdb::Exception& e) {
    fail(s, std::string("cannot read: ") + e.what());
  }
  return out;
}

}  // namespace

FieldSource load_field(const SceneDesc& s, bool with_scalar, const ScalarSink& sink) {
  if (s.field.kind == "vdb") return load_vdb(s, with_scalar, sink);
  std::string why;
  const auto f = flow::analytic_field(s.field.name, s.field.params, s.box_min, s.box_max, &why);
  if (!f) throw SceneError("field: " + why);
  FieldSource out;
  out.placement = s.placement();
  out.field = flow::sample_field(*f, s.resolution, out.placement);
  return out;
}

}  // namespace vlic::scene
