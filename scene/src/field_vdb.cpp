// The OpenVDB adapter for vector fields. OpenVDB's exceptions are caught here.
#include "vlic/flow/field.h"
#include "vlic/scene/field_source.h"
#include "vlic/scene/internal/vdb_io.h"

#include <openvdb/openvdb.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>

namespace vlic::scene {

namespace {

[[noreturn]] void fail(const SceneDesc& s, const std::string& what) {
  throw SceneError(s.field.file.string() + ": " + what);
}

bool undefined(double x, const std::optional<double>& u) {
  if (!std::isfinite(x)) return true;
  return u && std::abs(x - *u) <= 1e-6 * std::abs(*u);
}

// Resamples `grid` onto the dense placement; marks undefined voxels in `mask`.
template <class GridT>
void resample_vector(const GridT& grid, const SceneDesc& s, FieldSource& out) {
  const flow::Dims d = s.resolution;
  const auto& xf = grid.transform();
  tbb::parallel_for(tbb::blocked_range<int>(0, d.z), [&](const tbb::blocked_range<int>& r) {
    auto acc = grid.getConstAccessor();
    for (int k = r.begin(); k != r.end(); ++k)
      for (int j = 0; j < d.y; ++j)
        for (int i = 0; i < d.x; ++i) {
          const glm::dvec3 w = out.placement.origin + (glm::dvec3(i, j, k) + 0.5) * out.placement.spacing;
          const openvdb::Vec3d ip = xf.worldToIndex(openvdb::Vec3d(w.x, w.y, w.z));
          const openvdb::Coord c0(static_cast<int>(std::floor(ip.x())), static_cast<int>(std::floor(ip.y())),
                                  static_cast<int>(std::floor(ip.z())));
          const double tx = ip.x() - c0.x(), ty = ip.y() - c0.y(), tz = ip.z() - c0.z();
          glm::dvec3 v(0.0);
          bool ok = true;
          for (int corner = 0; corner < 8 && ok; ++corner) {
            const int a = corner & 1, b = (corner >> 1) & 1, c = (corner >> 2) & 1;
            const double wgt = (a ? tx : 1 - tx) * (b ? ty : 1 - ty) * (c ? tz : 1 - tz);
            if (wgt <= 1e-12) continue;  // a corner with no weight cannot poison the sample
            const auto val = acc.getValue(c0.offsetBy(a, b, c));
            for (int q = 0; q < 3; ++q) ok = ok && !undefined(double(val[q]), s.field.undefined_value);
            v += wgt * glm::dvec3(val[0], val[1], val[2]);
          }
          const std::size_t o = out.field.index(i, j, k);
          if (!ok) {
            out.mask->values()[o] = 0;
            out.field.values()[o] = glm::vec3(0.0f);
          } else {
            out.field.values()[o] = glm::vec3(v);
          }
        }
  });
}

void resample_scalar(const openvdb::FloatGrid& grid, FieldSource& out) {
  const flow::Dims d = out.field.dims();
  out.voi_scalar = flow::ScalarVolume(d);
  tbb::parallel_for(tbb::blocked_range<int>(0, d.z), [&](const tbb::blocked_range<int>& r) {
    auto acc = grid.getConstAccessor();
    for (int k = r.begin(); k != r.end(); ++k)
      for (int j = 0; j < d.y; ++j)
        for (int i = 0; i < d.x; ++i) {
          const glm::dvec3 w = out.placement.origin + (glm::dvec3(i, j, k) + 0.5) * out.placement.spacing;
          const openvdb::Vec3d ip = grid.transform().worldToIndex(openvdb::Vec3d(w.x, w.y, w.z));
          const openvdb::Coord c0(static_cast<int>(std::floor(ip.x())), static_cast<int>(std::floor(ip.y())),
                                  static_cast<int>(std::floor(ip.z())));
          const double tx = ip.x() - c0.x(), ty = ip.y() - c0.y(), tz = ip.z() - c0.z();
          double v = 0.0;
          for (int corner = 0; corner < 8; ++corner) {
            const int a = corner & 1, b = (corner >> 1) & 1, c = (corner >> 2) & 1;
            const double wgt = (a ? tx : 1 - tx) * (b ? ty : 1 - ty) * (c ? tz : 1 - tz);
            if (wgt > 1e-12) v += wgt * acc.getValue(c0.offsetBy(a, b, c));
          }
          out.voi_scalar->at(i, j, k) = static_cast<float>(v);  // non-finite stays, range_mask drops it
        }
  });
}

void resample_mask(const openvdb::FloatGrid& grid, FieldSource& out) {
  const flow::Dims d = out.field.dims();
  tbb::parallel_for(tbb::blocked_range<int>(0, d.z), [&](const tbb::blocked_range<int>& r) {
    auto acc = grid.getConstAccessor();
    for (int k = r.begin(); k != r.end(); ++k)
      for (int j = 0; j < d.y; ++j)
        for (int i = 0; i < d.x; ++i) {
          const glm::dvec3 w = out.placement.origin + (glm::dvec3(i, j, k) + 0.5) * out.placement.spacing;
          const openvdb::Vec3d ip = grid.transform().worldToIndex(openvdb::Vec3d(w.x, w.y, w.z));
          // Nearest voxel: a mask is a label, not a quantity to interpolate.
          const openvdb::Coord c(static_cast<int>(std::lround(ip.x())), static_cast<int>(std::lround(ip.y())),
                                 static_cast<int>(std::lround(ip.z())));
          const float m = acc.getValue(c);
          if (!(m > 0.5f)) out.mask->at(i, j, k) = 0;
        }
  });
}

FieldSource load_vdb(const SceneDesc& s) {
  openvdb::initialize();
  std::error_code ec;
  if (!std::filesystem::exists(s.field.file, ec)) fail(s, "no such file");
  FieldSource out;
  try {
    const auto grids = internal::read_vdb_file(s.field.file);
    const openvdb::GridBase::Ptr base = internal::find_grid(*grids, s.field.grid);
    if (!base) fail(s, "no grid named \"" + s.field.grid + "\" (grids: " + internal::grid_names(*grids) + ")");
    if (base->activeVoxelCount() > flow::kMaxTotalVoxels) {
      fail(s, "grid \"" + s.field.grid + "\" has " + std::to_string(base->activeVoxelCount()) +
                  " active voxels, over the limit");
    }
    openvdb::FloatGrid::Ptr voi;
    if (!s.field.voi_grid.empty()) {
      const auto vb = internal::find_grid(*grids, s.field.voi_grid);
      if (!vb) fail(s, "no grid named \"" + s.field.voi_grid + "\" (voi_grid; grids: " + internal::grid_names(*grids) + ")");
      voi = openvdb::gridPtrCast<openvdb::FloatGrid>(vb);
      if (!voi) fail(s, "voi_grid \"" + s.field.voi_grid + "\" is " + vb->valueType() + ", expected float");
    }
    openvdb::FloatGrid::Ptr scalar;
    if (!s.voi.scalar.empty() && s.voi.scalar != "speed") {
      const auto sb = internal::find_grid(*grids, s.voi.scalar);
      if (!sb) fail(s, "no grid named \"" + s.voi.scalar + "\" (voi.scalar; grids: " + internal::grid_names(*grids) + ")");
      scalar = openvdb::gridPtrCast<openvdb::FloatGrid>(sb);
      if (!scalar) fail(s, "voi.scalar grid \"" + s.voi.scalar + "\" is " + sb->valueType() + ", expected float");
    }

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
    } else if (auto gd = openvdb::gridPtrCast<openvdb::Vec3DGrid>(base)) {
      resample_vector(*gd, s, out);
    } else {
      fail(s, "grid \"" + s.field.grid + "\" is " + base->valueType() + ", expected vec3s or vec3d");
    }
    if (voi) resample_mask(*voi, out);
    if (scalar) resample_scalar(*scalar, out);
  } catch (const openvdb::Exception& e) {
    fail(s, std::string("cannot read: ") + e.what());
  }
  return out;
}

}  // namespace

FieldSource load_field(const SceneDesc& s) {
  if (s.field.kind == "vdb") return load_vdb(s);
  std::string why;
  const auto f = flow::analytic_field(s.field.name, s.field.params, s.box_min, s.box_max, &why);
  if (!f) throw SceneError("field: " + why);
  FieldSource out;
  out.placement = s.placement();
  out.field = flow::sample_field(*f, s.resolution, out.placement);
  return out;
}

}  // namespace vlic::scene
