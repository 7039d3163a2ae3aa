#include "vlic/protocol/codec.h"

#include "json_reader.h"
#include "request_readers.h"

#include <string>

namespace vlic::protocol {

using namespace internal;

namespace {

// A view file's entries: a key, the request type it stands for, and the reader that reads
// it into its member of ViewDoc. In ViewDoc's order, which the unknown-key refusal lists.
struct ViewEntry {
  const char* key;
  void (*read)(ObjectReader& body, ViewDoc& doc);
};

template <auto Member, auto Read>
void read_entry(ObjectReader& body, ViewDoc& doc) {
  doc.*Member = Read(body);
}

// "meshes": an object of mesh messages by name.
void read_meshes(ObjectReader& body, ViewDoc& doc) {
  const json& all = body.whole();
  if (all.size() > static_cast<std::size_t>(kMaxMeshes)) {
    refuse("view.meshes", "more than " + std::to_string(kMaxMeshes) + " meshes");
  }
  for (const auto& [name, value] : all.items()) {
    const std::string path = "view.meshes." + name.substr(0, 64);
    if (!value.is_object()) refuse(path, "not an object");
    ObjectReader mesh(value, path, body.limits());
    doc.meshes.push_back(read_mesh_fields(mesh, name, path));
    mesh.no_other_fields();
  }
  for (const auto& [name, value] : all.items()) body.skip(name.c_str());
}

constexpr ViewEntry kViewEntries[] = {
    {"camera", read_entry<&ViewDoc::camera, read_camera_cmd>},
    {"render", read_entry<&ViewDoc::render, read_render_cmd>},
    {"transfer_function", read_entry<&ViewDoc::transfer_function, read_transfer_function_cmd>},
    {"lut_shift", read_entry<&ViewDoc::lut_shift, read_lut_shift_cmd>},
    {"clip_plane", read_entry<&ViewDoc::clip_plane, read_clip_plane_cmd>},
    {"vector_plane", read_entry<&ViewDoc::vector_plane, read_vector_plane_cmd>},
    {"voi", read_entry<&ViewDoc::voi, read_voi_cmd>},
    {"fusion", read_entry<&ViewDoc::fusion, read_fusion_cmd>},
    {"surface", read_entry<&ViewDoc::surface, read_surface_cmd>},
    {"clip_geometry", read_entry<&ViewDoc::clip_geometry, read_clip_geometry_cmd>},
    {"animation", read_entry<&ViewDoc::animation, read_animation_cmd>},
    {"time_geometry", read_entry<&ViewDoc::time_geometry, read_time_geometry_cmd>},
    {"meshes", read_meshes},
};

const ViewEntry* find_view_entry(const std::string& key) {
  for (const ViewEntry& e : kViewEntries) {
    if (key == e.key) return &e;
  }
  return nullptr;
}

// "camera, render, ...", for the refusal of an unknown key.
std::string view_keys() {
  std::string keys;
  for (const ViewEntry& e : kViewEntries) {
    if (!keys.empty()) keys += ", ";
    keys += e.key;
  }
  return keys;
}

}  // namespace

Decoded<ViewDoc> decode_view(std::string_view text, const Limits& limits) {
  // A view file has no id: its refusals carry none.
  return decode_or_refuse<ViewDoc>([&](std::optional<std::int64_t>&) {
    const json j = parse_checked(text, limits);
    ViewDoc doc;
    for (const auto& [key, value] : j.items()) {
      const ViewEntry* entry = find_view_entry(key);
      if (!entry) refuse("view." + key, "unknown field (" + view_keys() + ")");
      if (!value.is_object()) refuse("view." + key, "not an object");
      // Each entry is read by the reader of the message it stands for, so the rules are the
      // same. Envelope fields in an entry are passed over: view files have been accepted
      // with them.
      ObjectReader body(value, key, limits);
      skip_envelope(body);
      entry->read(body, doc);
      body.no_other_fields();
    }
    return doc;
  });
}

}  // namespace vlic::protocol
