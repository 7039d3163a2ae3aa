// The OpenVDB and manifest adapter of the bundle. OpenVDB's exceptions are caught here
// and turned into SceneError.
#include "vlic/scene/bundle.h"

#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Dense.h>
#include <nlohmann/json.hpp>

#include "vlic/scene/internal/contained.h"
#include "vlic/scene/internal/manifest.h"
#include "vlic/scene/internal/time_data.h"
#include "vlic/scene/internal/vdb_io.h"

#include <signal.h>
#include <unistd.h>

#include <cerrno>

#include <fstream>
#include <sstream>

namespace vlic::scene {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

constexpr const char* kManifest = "manifest.json";
constexpr const char* kLicFile = "lic.vdb";
constexpr const char* kLicGrid = "lic";
constexpr const char* kVoiGrid = "voi";
constexpr int kBundleVersion = 2;

json vec_json(const glm::dvec3& v) {
  return json::array({v.x, v.y, v.z});
}

using DenseXYZ = openvdb::tools::Dense<float, openvdb::tools::LayoutXYZ>;

openvdb::CoordBBox dense_bbox(const flow::Dims& d) {
  return {openvdb::Coord(0, 0, 0), openvdb::Coord(d.x - 1, d.y - 1, d.z - 1)};
}

openvdb::FloatGrid::Ptr dense_grid(const Bundle& b, const flow::ScalarVolume& v, const char* name) {
  auto grid = openvdb::FloatGrid::create(0.0f);
  grid->setName(name);
  grid->setGridClass(openvdb::GRID_UNKNOWN);
  // VDB index (i,j,k) is the voxel centre: world = origin + (ijk + 0.5) * spacing.
  const glm::dvec3 t = b.placement.origin + 0.5 * b.placement.spacing;
  auto map = std::make_shared<openvdb::math::ScaleTranslateMap>(
      openvdb::Vec3d(b.placement.spacing.x, b.placement.spacing.y, b.placement.spacing.z),
      openvdb::Vec3d(t.x, t.y, t.z));
  grid->setTransform(std::make_shared<openvdb::math::Transform>(map));
  // Dense wraps our memory; copyFromDense only reads it.
  DenseXYZ dense(dense_bbox(v.dims()), const_cast<float*>(v.data()));
  openvdb::tools::copyFromDense(dense, *grid, 0.0f);
  return grid;
}

void write_vdb(const Bundle& b, const fs::path& file) {
  openvdb::initialize();
  openvdb::GridPtrVec grids{dense_grid(b, b.lic, kLicGrid)};
  if (b.mask) {
    flow::ScalarVolume m(b.mask->dims());
    for (std::size_t i = 0; i < m.size(); ++i) m.values()[i] = b.mask->values()[i] ? 1.0f : 0.0f;
    grids.push_back(dense_grid(b, m, kVoiGrid));
  }
  openvdb::io::File out(file.string());
  out.setCompression(openvdb::io::COMPRESS_BLOSC);
  out.write(grids);
  out.close();
}

flow::ScalarVolume read_grid(const openvdb::GridPtrVec& grids, const fs::path& file, const char* name,
                             const flow::Dims& dims) {
  openvdb::GridBase::Ptr base = internal::find_grid(grids, name);
  if (!base) throw SceneError(file.string() + ": no grid \"" + name + "\"");
  auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(base);
  if (!grid) {
    throw SceneError(file.string() + ": grid \"" + name + "\" is " + base->valueType() + ", expected float");
  }
  const openvdb::CoordBBox active = grid->evalActiveVoxelBoundingBox();
  if (!active.empty() && !dense_bbox(dims).isInside(active)) {
    throw SceneError(file.string() + ": grid \"" + name + "\" has voxels outside the manifest's dimensions");
  }
  flow::ScalarVolume vol(dims);  // dims were checked by the caller
  DenseXYZ dense(dense_bbox(dims), vol.data());
  openvdb::tools::copyToDense(*grid, dense);
  return vol;
}

void read_vdb(const fs::path& file, const flow::Dims& dims, bool has_mask, Bundle& b) {
  const auto grids = internal::read_vdb_file(file);
  b.lic = read_grid(*grids, file, kLicGrid, dims);
  if (has_mask) {
    const flow::ScalarVolume m = read_grid(*grids, file, kVoiGrid, dims);
    b.mask = flow::ByteVolume(dims);
    for (std::size_t i = 0; i < m.size(); ++i) b.mask->values()[i] = m.values()[i] > 0.5f;
  }
}

flow::Dims dims_from(const json& j) {
  if (!j.is_array() || j.size() != 3) throw SceneError("manifest.dims: must be 3 integers");
  for (const auto& v : j) {
    if (!v.is_number_integer()) throw SceneError("manifest.dims: must be 3 integers");
  }
  const auto x = j[0].get<std::int64_t>(), y = j[1].get<std::int64_t>(), z = j[2].get<std::int64_t>();
  for (const auto v : {x, y, z}) {
    if (v < 1 || v > flow::kMaxAxisVoxels) throw SceneError("manifest.dims: out of range");
  }
  flow::Dims d{static_cast<int>(x), static_cast<int>(y), static_cast<int>(z)};
  try {
    flow::check_dims(d);
  } catch (const std::invalid_argument& e) {
    throw SceneError(std::string("manifest.dims: ") + e.what());
  }
  return d;
}

glm::dvec3 vec_from(const json& j, const char* what) {
  if (!j.is_array() || j.size() != 3) throw SceneError(std::string("manifest.") + what + ": must be 3 numbers");
  glm::dvec3 v;
  for (int a = 0; a < 3; ++a) {
    if (!j[a].is_number()) throw SceneError(std::string("manifest.") + what + ": must be 3 numbers");
    v[a] = j[a].get<double>();
    if (!std::isfinite(v[a])) throw SceneError(std::string("manifest.") + what + ": not finite");
  }
  return v;
}

}  // namespace

void write_bundle(const Bundle& b, const fs::path& dir) {
  const fs::path tmp = dir.parent_path() / (dir.filename().string() + ".tmp-" + std::to_string(::getpid()));
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp);
  try {
    write_vdb(b, tmp / kLicFile);
  } catch (const openvdb::Exception& e) {
    fs::remove_all(tmp, ec);
    throw SceneError((tmp / kLicFile).string() + ": cannot write: " + e.what());
  }
  const std::string digest = internal::file_digest(tmp / kLicFile);
  const auto vdb_bytes = fs::file_size(tmp / kLicFile);
  json files = {{kLicFile, {{"bytes", vdb_bytes}, {"fnv1a64", digest}}}};
  json time;
  if (b.time) {
    try {
      time = internal::write_time_data(*b.time, b.placement, tmp, files);
    } catch (const SceneError&) {
      fs::remove_all(tmp, ec);
      throw;
    }
  }
  json grids = {{"lic", {{"file", kLicFile}, {"grid", kLicGrid}, {"type", "float"}}}};
  if (b.mask) grids["voi"] = {{"file", kLicFile}, {"grid", kVoiGrid}, {"type", "float"}};
  json timings = json::array();
  for (const auto& t : b.timings) timings.push_back({{"stage", t.stage}, {"seconds", t.seconds}});
  json m = {
      {"format", "vlic-bundle"},
      {"version", kBundleVersion},
      {"scene", b.scene_name},
      {"bake_hash", b.hash},
      {"dims", json::array({b.lic.dims().x, b.lic.dims().y, b.lic.dims().z})},
      {"origin", vec_json(b.placement.origin)},
      {"spacing", vec_json(b.placement.spacing)},
      {"grids", grids},
      {"files", files},
      {"lic_stats",
       {{"streamlines", b.lic_stats.streamlines},
        {"steps", b.lic_stats.steps},
        {"min_hits", b.lic_stats.min_hits},
        {"mean_hits", b.lic_stats.mean_hits}}},
      {"quantize", {{"lo", b.window.lo}, {"hi", b.window.hi}}},
      {"histogram", b.histogram},
      {"timings", timings},
  };
  if (b.time) m["time"] = time;  // absent: a bundle without time surfaces, as before
  {
    std::ofstream out(tmp / kManifest);
    out << m.dump(2) << '\n';
    out.close();
    if (!out) {
      fs::remove_all(tmp, ec);
      throw SceneError((tmp / kManifest).string() + ": cannot write");
    }
  }
  // An old bundle of the same name (an unreadable one being rebuilt) moves aside first and
  // goes only once the new one is in place: if the rename fails, it comes back.
  const fs::path old = dir.parent_path() / (dir.filename().string() + ".old-" + std::to_string(::getpid()));
  fs::remove_all(old, ec);
  const bool had_old = fs::exists(dir, ec) && (fs::rename(dir, old, ec), !ec);
  fs::create_directories(dir.parent_path(), ec);
  fs::rename(tmp, dir, ec);
  if (ec) {
    const std::string why = ec.message();
    fs::remove_all(tmp, ec);
    // Another process may have written the same bundle meanwhile: theirs is as good.
    if (fs::exists(dir / kManifest)) {
      if (had_old) fs::remove_all(old, ec);
      return;
    }
    if (had_old) fs::rename(old, dir, ec);
    throw SceneError(dir.string() + ": cannot write bundle: " + why);
  }
  if (had_old) fs::remove_all(old, ec);
}

namespace internal {

Manifest parse_manifest(std::string_view text, const fs::path& dir) {
  const fs::path mf = dir / kManifest;
  json m;
  try {
    m = json::parse(text);
  } catch (const json::exception& e) {
    throw SceneError(mf.string() + ": not valid JSON: " + e.what());
  }
  Manifest r;
  try {
    if (m.value("format", "") != "vlic-bundle") throw SceneError("manifest.format: not a vlic bundle");
    if (m.value("version", 0) != kBundleVersion) {
      throw SceneError("manifest.version: unsupported (expected " + std::to_string(kBundleVersion) + ")");
    }
    r.scene_name = m.at("scene").get<std::string>();
    r.hash = m.at("bake_hash").get<std::string>();
    r.dims = dims_from(m.at("dims"));
    r.placement.origin = vec_from(m.at("origin"), "origin");
    r.placement.spacing = vec_from(m.at("spacing"), "spacing");
    if (!(r.placement.spacing.x > 0 && r.placement.spacing.y > 0 && r.placement.spacing.z > 0)) {
      throw SceneError("manifest.spacing: must be positive");
    }
    r.window.lo = m.at("quantize").at("lo").get<float>();
    r.window.hi = m.at("quantize").at("hi").get<float>();
    if (!(std::isfinite(r.window.lo) && std::isfinite(r.window.hi) && r.window.hi > r.window.lo)) {
      throw SceneError("manifest.quantize: need finite lo < hi");
    }
    for (const auto& t : m.value("timings", json::array())) {
      r.timings.push_back({t.at("stage").get<std::string>(), t.at("seconds").get<double>()});
    }
    r.has_mask = m.at("grids").contains("voi");
    if (m.contains("lic_stats")) {
      const json& st = m["lic_stats"];
      r.lic_stats = {st.value("streamlines", 0.0), st.value("steps", 0.0), st.value("min_hits", 0.0),
                     st.value("mean_hits", 0.0)};
    }
    const json& fm = m.at("files").at(kLicFile);
    r.lic_bytes = fm.at("bytes").get<std::uintmax_t>();
    r.lic_digest = fm.at("fnv1a64").get<std::string>();
    r.files = m.at("files");
    if (m.contains("time")) r.time = m["time"];
  } catch (const SceneError& e) {
    throw SceneError(dir.string() + ": " + e.what());
  } catch (const json::exception& e) {
    throw SceneError(mf.string() + ": malformed manifest: " + e.what());
  }
  return r;
}

}  // namespace internal

Bundle read_bundle(const fs::path& dir) {
  const fs::path mf = dir / kManifest;
  std::error_code ec;
  const auto size = fs::file_size(mf, ec);
  if (ec) throw SceneError(mf.string() + ": cannot read: " + ec.message());
  if (size > internal::kMaxManifestBytes) throw SceneError(mf.string() + ": larger than 1 MiB");
  std::stringstream ss;
  {
    std::ifstream in(mf);
    ss << in.rdbuf();
  }
  const internal::Manifest m = internal::parse_manifest(ss.str(), dir);
  Bundle b;
  b.scene_name = m.scene_name;
  b.hash = m.hash;
  b.placement = m.placement;
  b.window = m.window;
  b.timings = m.timings;
  b.lic_stats = m.lic_stats;
  try {
    // Size and checksum first: a truncated or altered file never reaches OpenVDB.
    std::error_code fec;
    const auto actual = fs::file_size(dir / kLicFile, fec);
    if (fec) throw SceneError((dir / kLicFile).string() + ": cannot read: " + fec.message());
    if (actual != m.lic_bytes) {
      throw SceneError((dir / kLicFile).string() + ": " + std::to_string(actual) + " bytes, manifest says " +
                       std::to_string(m.lic_bytes) + " (truncated or replaced)");
    }
    if (internal::file_digest(dir / kLicFile) != m.lic_digest) {
      throw SceneError((dir / kLicFile).string() + ": checksum differs from the manifest's (corrupt)");
    }
    read_vdb(dir / kLicFile, m.dims, m.has_mask, b);
    if (m.time) b.time = internal::read_time_data(*m.time, m.files, dir, m.dims);
  } catch (const SceneError& e) {
    throw SceneError(dir.string() + ": " + e.what());
  } catch (const json::exception& e) {
    throw SceneError(mf.string() + ": malformed manifest: " + e.what());
  } catch (const openvdb::Exception& e) {
    throw SceneError((dir / kLicFile).string() + ": cannot read: " + e.what());
  }
  b.lic8 = flow::quantize(b.lic, b.window, b.mask ? &*b.mask : nullptr);
  b.histogram = flow::histogram(b.lic8);
  return b;
}

fs::path bundle_dir(const fs::path& cache_root, const SceneDesc& s) {
  return cache_root / (s.name + "-" + bake_hash(s));
}

std::vector<fs::path> remove_orphaned_partials(const fs::path& cache_root) {
  std::vector<fs::path> removed;
  std::error_code ec;
  for (fs::directory_iterator it(cache_root, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    // A new bundle being written (.tmp-PID), or an old one moved aside while the new one
    // took its place (.old-PID).
    auto at = name.rfind(".tmp-");
    if (at == std::string::npos) at = name.rfind(".old-");
    if (at == std::string::npos || at + 5 >= name.size()) continue;
    const std::string digits = name.substr(at + 5);
    if (digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos) continue;
    const pid_t pid = static_cast<pid_t>(std::stol(digits));
    // A process that still runs may be writing it (kill(pid, 0) fails with ESRCH only
    // when there is no such process).
    if (pid <= 0 || pid == ::getpid() || ::kill(pid, 0) == 0 || errno != ESRCH) continue;
    std::error_code rec;
    fs::remove_all(it->path(), rec);
    if (!rec) removed.push_back(it->path());
  }
  return removed;
}

Bundle load_or_bake(const SceneDesc& s, const fs::path& cache_root, const BakeProgress& progress, bool* baked,
                    flow::VectorVolume* field_out, std::string* rebaked_why, const BakeOptions& opt) {
  const fs::path dir = bundle_dir(cache_root, s);
  if (rebaked_why) rebaked_why->clear();
  if (fs::exists(dir / kManifest)) {
    try {
      Bundle b = read_bundle(dir);
      if (b.hash == bake_hash(s)) {
        if (baked) *baked = false;
        return b;
      }
      if (rebaked_why) *rebaked_why = "its hash differs from the scene's";
    } catch (const internal::CannotCheck&) {
      throw;  // this machine's reader, not the bundle, failed: a bake would meet it too
    } catch (const SceneError& e) {
      // An unreadable cache entry is rebuilt below, not fatal; the caller says why.
      if (rebaked_why) *rebaked_why = e.what();
    }
  }
  (void)remove_orphaned_partials(cache_root);
  Bundle b = bake(s, progress, field_out, opt);
  write_bundle(b, dir);
  if (baked) *baked = true;
  return b;
}

}  // namespace vlic::scene
