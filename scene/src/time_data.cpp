// The time data of a bundle on disk: time.bin (the time surfaces, a small binary format
// described in internal/time_data.h) and time.vdb (arrival time and subsets). OpenVDB's
// exceptions are caught here and turned into SceneError.
#include "vlic/scene/internal/time_data.h"

#include "vlic/scene/internal/vdb_io.h"

#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Dense.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

namespace vlic::scene::internal {

using nlohmann::json;
namespace fs = std::filesystem;

// The format is little-endian and written by copying memory.
static_assert(std::endian::native == std::endian::little, "time.bin I/O assumes a little-endian host");

namespace {

constexpr char kMagic[8] = {'V', 'L', 'I', 'C', 'T', 'S', 'F', '\0'};
constexpr std::size_t kHeaderBytes = 96;
constexpr const char* kTauGrid = "tau";
constexpr const char* kSubsetsGrid = "subsets";

[[noreturn]] void fail(const fs::path& file, const std::string& what) {
  throw SceneError(file.string() + ": " + what);
}

template <class T>
void put(std::string& out, const T& v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.append(b, sizeof(T));
}

template <class T>
T get(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

/// Reads exactly `n` bytes or fails naming the file.
void read_exact(std::ifstream& in, const fs::path& file, char* dst, std::size_t n) {
  if (n && !in.read(dst, static_cast<std::streamsize>(n))) fail(file, "truncated (read past its end)");
}

}  // namespace

void write_time_surfaces(const flow::TimeSurfaces& ts, const fs::path& file) {
  const std::size_t steps1 = ts.positions.size();
  if (steps1 < 2 || steps1 - 1 > kMaxTimeSteps) fail(file, "cannot write " + std::to_string(steps1) + " surfaces");
  const std::size_t nv = ts.born.size();
  if (nv < 1 || nv > kMaxTimeVertices || ts.state.size() != nv) fail(file, "cannot write: inconsistent vertex counts");
  if (ts.triangles.size() != steps1) fail(file, "cannot write: a topology per step is needed");
  for (const auto& p : ts.positions) {
    if (p.size() != nv) fail(file, "cannot write: a step with a different vertex count");
  }
  std::string out;
  out.append(kMagic, sizeof kMagic);
  put<std::uint32_t>(out, kTimeFileVersion);
  put<std::uint32_t>(out, ts.closed_seed ? 1u : 0u);
  put<double>(out, ts.dt);
  put<std::uint32_t>(out, static_cast<std::uint32_t>(steps1 - 1));
  put<std::uint32_t>(out, static_cast<std::uint32_t>(nv));
  const flow::TimeSurfaceReport& r = ts.report;
  for (const long v : {r.splits, r.swaps, r.left_domain, r.stalled, r.non_finite, long(r.vertex_limit_reached),
                       r.vertices, r.triangles}) {
    put<std::int64_t>(out, v);
  }
  for (const auto& t : ts.triangles) {
    if (t.size() > kMaxTimeTriangles) fail(file, "cannot write: too many triangles");
    put<std::uint32_t>(out, static_cast<std::uint32_t>(t.size()));
  }
  for (const int b : ts.born) put<std::int32_t>(out, b);
  for (const flow::VertexState s : ts.state) put<std::uint8_t>(out, static_cast<std::uint8_t>(s));
  for (const auto& step : ts.positions) {
    for (const glm::dvec3& p : step) {
      put<double>(out, p.x);
      put<double>(out, p.y);
      put<double>(out, p.z);
    }
  }
  for (const auto& step : ts.triangles) {
    for (const auto& t : step) {
      for (const std::uint32_t i : t) put<std::uint32_t>(out, i);
    }
  }
  std::ofstream f(file, std::ios::binary | std::ios::trunc);
  f.write(out.data(), static_cast<std::streamsize>(out.size()));
  f.close();
  if (!f) fail(file, "cannot write");
}

flow::TimeSurfaces read_time_surfaces(const fs::path& file) {
  std::error_code ec;
  const std::uintmax_t size = fs::file_size(file, ec);
  if (ec) fail(file, "cannot read: " + ec.message());
  if (size > kMaxTimeFileBytes)
    fail(file, std::to_string(size) + " bytes, over the limit of " + std::to_string(kMaxTimeFileBytes));
  if (size < kHeaderBytes) fail(file, "truncated (" + std::to_string(size) + " bytes, shorter than the header)");
  std::ifstream in(file, std::ios::binary);
  if (!in) fail(file, "cannot open");
  char h[kHeaderBytes];
  read_exact(in, file, h, kHeaderBytes);
  if (std::memcmp(h, kMagic, sizeof kMagic) != 0) fail(file, "not a vlic time-surface file (bad magic)");
  const auto version = get<std::uint32_t>(h + 8);
  if (version != kTimeFileVersion) {
    fail(file,
         "unsupported version " + std::to_string(version) + " (expected " + std::to_string(kTimeFileVersion) + ")");
  }
  const auto flags = get<std::uint32_t>(h + 12);
  if (flags & ~1u) fail(file, "unknown flags " + std::to_string(flags));
  const auto dt = get<double>(h + 16);
  if (!(std::isfinite(dt) && dt > 0.0)) fail(file, "dt must be finite and > 0");
  const auto steps = get<std::uint32_t>(h + 24);
  if (steps < 1 || steps > kMaxTimeSteps) {
    fail(file, "steps " + std::to_string(steps) + " out of range [1, " + std::to_string(kMaxTimeSteps) + "]");
  }
  const auto nv = get<std::uint32_t>(h + 28);
  if (nv < 1 || nv > kMaxTimeVertices) {
    fail(file, "vertex count " + std::to_string(nv) + " out of range [1, " + std::to_string(kMaxTimeVertices) + "]");
  }
  std::int64_t rep[8];
  for (int i = 0; i < 8; ++i) {
    rep[i] = get<std::int64_t>(h + 32 + 8 * i);
    if (rep[i] < 0) fail(file, "negative count in the report");
  }
  if (rep[5] > 1) fail(file, "report's vertex_limit_reached must be 0 or 1");

  const std::size_t n_steps = std::size_t{steps} + 1;
  // Everything below is bounded by the limits above (at most ~4e11 bytes: no overflow).
  std::uintmax_t expected = kHeaderBytes + 4 * std::uintmax_t{n_steps};
  if (size < expected)
    fail(file,
         "truncated (" + std::to_string(size) + " bytes, the header needs at least " + std::to_string(expected) + ")");
  std::vector<std::uint32_t> tri_counts(n_steps);
  read_exact(in, file, reinterpret_cast<char*>(tri_counts.data()), 4 * n_steps);
  std::uintmax_t total_tris = 0;
  for (std::size_t k = 0; k < n_steps; ++k) {
    if (tri_counts[k] > kMaxTimeTriangles) {
      fail(file, "step " + std::to_string(k) + ": " + std::to_string(tri_counts[k]) + " triangles, over the limit of " +
                     std::to_string(kMaxTimeTriangles));
    }
    total_tris += tri_counts[k];
  }
  expected += 5 * std::uintmax_t{nv} + 24 * std::uintmax_t{nv} * n_steps + 12 * total_tris;
  if (size != expected) {
    fail(file, std::string(size < expected ? "truncated" : "corrupt") + " (" + std::to_string(size) +
                   " bytes, the header says " + std::to_string(expected) + ")");
  }

  flow::TimeSurfaces ts;
  ts.closed_seed = (flags & 1u) != 0;
  ts.dt = dt;
  ts.report = {rep[0], rep[1], rep[2], rep[3], rep[4], rep[5] != 0, rep[6], rep[7]};
  std::vector<std::int32_t> born(nv);
  read_exact(in, file, reinterpret_cast<char*>(born.data()), 4 * std::size_t{nv});
  ts.born.resize(nv);
  for (std::size_t v = 0; v < nv; ++v) {
    if (born[v] < 0 || born[v] > static_cast<std::int32_t>(steps)) {
      fail(file, "vertex " + std::to_string(v) + " born at step " + std::to_string(born[v]) + ", outside [0, " +
                     std::to_string(steps) + "]");
    }
    ts.born[v] = born[v];
  }
  std::vector<std::uint8_t> state(nv);
  read_exact(in, file, reinterpret_cast<char*>(state.data()), nv);
  ts.state.resize(nv);
  for (std::size_t v = 0; v < nv; ++v) {
    if (state[v] > static_cast<std::uint8_t>(flow::VertexState::kNonFinite)) {
      fail(file, "vertex " + std::to_string(v) + " has unknown state " + std::to_string(state[v]));
    }
    ts.state[v] = static_cast<flow::VertexState>(state[v]);
  }
  ts.positions.resize(n_steps);
  std::vector<double> xyz(3 * std::size_t{nv});
  for (std::size_t k = 0; k < n_steps; ++k) {
    read_exact(in, file, reinterpret_cast<char*>(xyz.data()), 8 * xyz.size());
    auto& step = ts.positions[k];
    step.resize(nv);
    for (std::size_t v = 0; v < nv; ++v) {
      step[v] = {xyz[3 * v], xyz[3 * v + 1], xyz[3 * v + 2]};
      if (!(std::isfinite(step[v].x) && std::isfinite(step[v].y) && std::isfinite(step[v].z))) {
        fail(file, "step " + std::to_string(k) + ": vertex " + std::to_string(v) + " is not finite");
      }
    }
  }
  ts.triangles.resize(n_steps);
  for (std::size_t k = 0; k < n_steps; ++k) {
    auto& tris = ts.triangles[k];
    tris.resize(tri_counts[k]);
    read_exact(in, file, reinterpret_cast<char*>(tris.data()), 12 * std::size_t{tri_counts[k]});
    for (std::size_t t = 0; t < tris.size(); ++t) {
      for (const std::uint32_t i : tris[t]) {
        if (i >= nv) {
          fail(file, "step " + std::to_string(k) + ": triangle " + std::to_string(t) + " uses vertex " +
                         std::to_string(i) + " of " + std::to_string(nv));
        }
      }
    }
  }
  static_assert(sizeof(std::array<std::uint32_t, 3>) == 12);
  return ts;
}

namespace {

openvdb::CoordBBox dense_bbox(const flow::Dims& d) {
  return {openvdb::Coord(0, 0, 0), openvdb::Coord(d.x - 1, d.y - 1, d.z - 1)};
}

// Same transform as lic.vdb: VDB index (i,j,k) is the voxel centre.
openvdb::math::Transform::Ptr voxel_transform(const flow::Placement& p) {
  const glm::dvec3 t = p.origin + 0.5 * p.spacing;
  auto map = std::make_shared<openvdb::math::ScaleTranslateMap>(openvdb::Vec3d(p.spacing.x, p.spacing.y, p.spacing.z),
                                                                openvdb::Vec3d(t.x, t.y, t.z));
  return std::make_shared<openvdb::math::Transform>(map);
}

template <class GridT>
typename GridT::Ptr dense_grid(const flow::Dims& dims, const typename GridT::ValueType* data, const char* name,
                               const flow::Placement& p) {
  using V = typename GridT::ValueType;
  auto grid = GridT::create(V(0));
  grid->setName(name);
  grid->setGridClass(openvdb::GRID_UNKNOWN);
  grid->setTransform(voxel_transform(p));
  // Dense wraps our memory; copyFromDense only reads it.
  openvdb::tools::Dense<V, openvdb::tools::LayoutXYZ> dense(dense_bbox(dims), const_cast<V*>(data));
  openvdb::tools::copyFromDense(dense, *grid, V(0));
  return grid;
}

template <class GridT>
std::vector<typename GridT::ValueType> read_dense(const openvdb::GridPtrVec& grids, const fs::path& file,
                                                  const char* name, const char* type, const flow::Dims& dims) {
  using V = typename GridT::ValueType;
  openvdb::GridBase::Ptr base = find_grid(grids, name);
  if (!base) fail(file, std::string("no grid \"") + name + "\" (has: " + grid_names(grids) + ")");
  auto grid = openvdb::gridPtrCast<GridT>(base);
  if (!grid) fail(file, std::string("grid \"") + name + "\" is " + base->valueType() + ", expected " + type);
  const openvdb::CoordBBox active = grid->evalActiveVoxelBoundingBox();
  if (!active.empty() && !dense_bbox(dims).isInside(active)) {
    fail(file, std::string("grid \"") + name + "\" has voxels outside the manifest's dimensions");
  }
  std::vector<V> out(dims.count(), V(0));  // dims were checked by the caller
  openvdb::tools::Dense<V, openvdb::tools::LayoutXYZ> dense(dense_bbox(dims), out.data());
  openvdb::tools::copyToDense(*grid, dense);
  return out;
}

json file_entry(const fs::path& file) {
  return {{"bytes", fs::file_size(file)}, {"fnv1a64", file_digest(file)}};
}

// Size and checksum first: a truncated or altered file is reported as such.
void check_file(const fs::path& dir, const char* name, const json& files) {
  const fs::path file = dir / name;
  if (!files.contains(name)) throw SceneError(std::string("manifest.files: no entry for ") + name);
  const json& fm = files.at(name);
  std::error_code ec;
  const auto actual = fs::file_size(file, ec);
  if (ec) fail(file, "cannot read: " + ec.message());
  const auto said = fm.at("bytes").get<std::uintmax_t>();
  if (actual != said) {
    fail(file, std::to_string(actual) + " bytes, manifest says " + std::to_string(said) + " (truncated or replaced)");
  }
  if (file_digest(file) != fm.at("fnv1a64").get<std::string>())
    fail(file, "checksum differs from the manifest's (corrupt)");
}

long count_from(const json& j, const char* key) {
  const json& v = j.at(key);
  if (!v.is_number_integer() || v.get<std::int64_t>() < 0) {
    throw SceneError(std::string("manifest.time.agreement.") + key + ": must be a non-negative integer");
  }
  return static_cast<long>(v.get<std::int64_t>());
}

}  // namespace

json write_time_data(const TimeData& t, const flow::Placement& placement, const fs::path& dir, json& files) {
  const fs::path bin = dir / kTimeSurfacesFile;
  const fs::path vdb = dir / kTimeVolumesFile;
  write_time_surfaces(t.surfaces, bin);
  if (t.tau.dims() != t.subsets.dims()) fail(vdb, "cannot write: tau and subsets differ in size");
  try {
    openvdb::initialize();
    std::vector<std::int32_t> subsets(t.subsets.values().begin(), t.subsets.values().end());
    openvdb::GridPtrVec grids{
        dense_grid<openvdb::FloatGrid>(t.tau.dims(), t.tau.data(), kTauGrid, placement),
        dense_grid<openvdb::Int32Grid>(t.subsets.dims(), subsets.data(), kSubsetsGrid, placement)};
    openvdb::io::File out(vdb.string());
    out.setCompression(openvdb::io::COMPRESS_BLOSC);
    out.write(grids);
    out.close();
  } catch (const openvdb::Exception& e) {
    fail(vdb, std::string("cannot write: ") + e.what());
  }
  files[kTimeSurfacesFile] = file_entry(bin);
  files[kTimeVolumesFile] = file_entry(vdb);
  const flow::TimeSurfaceReport& r = t.surfaces.report;
  json section = {
      {"surfaces", kTimeSurfacesFile},
      {"volumes", kTimeVolumesFile},
      {"grids",
       {{"tau", {{"grid", kTauGrid}, {"type", "float"}}}, {"subsets", {{"grid", kSubsetsGrid}, {"type", "int32"}}}}},
      {"steps", t.surfaces.steps()},
      {"dt", t.surfaces.dt},
      {"closed_seed", t.surfaces.closed_seed},
      {"bits", t.bits},
      {"subsets_form", t.lagrangian ? "lagrangian" : "eulerian"},
      {"simplify", t.simplify},
      {"vertices", t.surfaces.born.size()},
      {"triangles_last", t.surfaces.triangles.empty() ? 0 : t.surfaces.triangles.back().size()},
      {"report",
       {{"splits", r.splits},
        {"swaps", r.swaps},
        {"left_domain", r.left_domain},
        {"stalled", r.stalled},
        {"non_finite", r.non_finite},
        {"vertex_limit_reached", r.vertex_limit_reached}}},
  };
  if (t.agreement) {
    const flow::SubsetAgreement& a = *t.agreement;
    section["agreement"] = {{"voxels", a.voxels},
                            {"disagree", a.disagree},
                            {"near_surface", a.near_surface},
                            {"only_lagrangian", a.only_lagrangian},
                            {"only_eulerian", a.only_eulerian},
                            {"disagree_fraction", a.disagree_fraction()}};
  }
  return section;
}

TimeData read_time_data(const json& section, const json& files, const fs::path& dir, const flow::Dims& dims) {
  if (!section.is_object()) throw SceneError("manifest.time: must be an object");
  TimeData t;
  const json& bits = section.at("bits");
  if (!bits.is_number_integer() || bits.get<std::int64_t>() < 1 || bits.get<std::int64_t>() > 5) {
    throw SceneError("manifest.time.bits: must be an integer in [1, 5]");
  }
  t.bits = bits.get<int>();
  const std::string form = section.value("subsets_form", std::string("eulerian"));
  if (form != "eulerian" && form != "lagrangian") {
    throw SceneError("manifest.time.subsets_form: must be \"eulerian\" or \"lagrangian\"");
  }
  t.lagrangian = form == "lagrangian";
  t.simplify = section.at("simplify").get<double>();
  if (!(t.simplify >= 0.0 && t.simplify <= 0.1)) throw SceneError("manifest.time.simplify: must be in [0, 0.1]");
  const json& steps_j = section.at("steps");
  if (!steps_j.is_number_integer() || steps_j.get<std::int64_t>() < 1 || steps_j.get<std::int64_t>() > 254) {
    throw SceneError("manifest.time.steps: must be an integer in [1, 254]");
  }
  const int steps = steps_j.get<int>();
  if (section.contains("agreement")) {  // only from a bake that compared the two forms
    const json& a = section.at("agreement");
    t.agreement =
        flow::SubsetAgreement{count_from(a, "voxels"), count_from(a, "disagree"), count_from(a, "near_surface"),
                              count_from(a, "only_lagrangian"), count_from(a, "only_eulerian")};
  }

  check_file(dir, kTimeSurfacesFile, files);
  t.surfaces = read_time_surfaces(dir / kTimeSurfacesFile);
  if (t.surfaces.steps() != steps) {
    fail(dir / kTimeSurfacesFile,
         std::to_string(t.surfaces.steps()) + " steps, manifest says " + std::to_string(steps));
  }
  if (t.surfaces.dt != section.at("dt").get<double>()) fail(dir / kTimeSurfacesFile, "dt differs from the manifest's");

  const fs::path vdb = dir / kTimeVolumesFile;
  check_file(dir, kTimeVolumesFile, files);
  const auto grids = read_vdb_file(vdb);
  std::vector<float> tau;
  std::vector<std::int32_t> subsets;
  try {
    tau = read_dense<openvdb::FloatGrid>(*grids, vdb, kTauGrid, "float", dims);
    subsets = read_dense<openvdb::Int32Grid>(*grids, vdb, kSubsetsGrid, "int32", dims);
  } catch (const openvdb::Exception& e) {
    fail(vdb, std::string("cannot read: ") + e.what());
  }
  t.tau = flow::ScalarVolume(dims);
  t.subsets = flow::ByteVolume(dims);
  for (std::size_t i = 0; i < tau.size(); ++i) {
    // Arrival times are >= 0, +inf where the seed is not reached.
    if (!(tau[i] >= 0.0f)) fail(vdb, "grid \"tau\": voxel " + std::to_string(i) + " is negative or NaN");
    t.tau.values()[i] = tau[i];
    if (subsets[i] < 0 || subsets[i] > steps) {
      fail(vdb, "grid \"subsets\": voxel " + std::to_string(i) + " is " + std::to_string(subsets[i]) +
                    ", outside [0, " + std::to_string(steps) + "]");
    }
    t.subsets.values()[i] = static_cast<std::uint8_t>(subsets[i]);
  }
  return t;
}

}  // namespace vlic::scene::internal
