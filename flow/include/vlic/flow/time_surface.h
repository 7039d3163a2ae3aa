// Time surfaces (paper §6, Figs. 5 and 6): a triangulated seed surface advected through
// the flow, vertex by vertex, for K steps of dt (time lines: the velocity's magnitude is
// kept, unlike the arc-length streamlines of LIC), refined as the flow stretches it, and
// the closed time volumes built from them (paper §7, Fig. 8).
#pragma once

#include "vlic/flow/volume.h"

#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace vlic::flow {

/// Triangles in world units, wound counter-clockwise seen from the side the normal points
/// to. Vertices are shared between the triangles that use them.
struct TriMesh {
  std::vector<glm::dvec3> positions;
  std::vector<std::array<std::uint32_t, 3>> triangles;
};

/// Velocity v(p) in world units per unit time at the world point p. Must be safe to call
/// from several threads at once.
using VelocityField = std::function<glm::dvec3(const glm::dvec3&)>;

/// The velocity of a sampled field: trilinear between voxel centres (clamped at the
/// border), world units. Keeps a reference: `field` must outlive the returned function.
[[nodiscard]] VelocityField sampled_velocity(const VectorVolume& field, const Placement& placement);

/// An axis-aligned box in world units.
struct Box {
  glm::dvec3 lo{0.0};
  glm::dvec3 hi{1.0};
};

/// The box covered by a volume's voxels: [origin, origin + dims * spacing].
[[nodiscard]] Box domain_box(Dims dims, const Placement& placement);

/// The seed of a set of time surfaces: a rectangle (open), or a sphere or a box (closed).
struct SeedShape {
  enum class Kind : std::uint8_t { kRectangle, kSphere, kBox };
  Kind kind = Kind::kRectangle;
  glm::dvec3 centre{0.5};
  // Rectangle: unit normal, and the direction of its first side (made orthogonal to the
  // normal; any non-parallel vector), full side lengths, quads per side.
  glm::dvec3 normal{1.0, 0.0, 0.0};
  glm::dvec3 u_axis{0.0, 1.0, 0.0};
  glm::dvec2 extent{1.0, 1.0};
  glm::ivec2 resolution{16, 16};
  // Sphere: radius and the number of subdivisions of an icosahedron (0..6).
  double radius = 0.1;
  int subdivisions = 2;
  // Box: side lengths along u_axis, normal x u_axis and normal (the box turns with them),
  // and resolution.x quads along every edge.
  glm::dvec3 size{0.2};

  [[nodiscard]] bool closed() const { return kind != Kind::kRectangle; }
  friend bool operator==(const SeedShape&, const SeedShape&) = default;
};

/// The seed's triangles: a rectangle of (ru+1)(rv+1) vertices and 2 ru rv triangles facing
/// `normal`, an icosphere facing outwards, or a box of 6 r^2 quads (r = resolution.x; its
/// vertices shared along the edges, so the mesh is closed) facing outwards. Throws
/// std::invalid_argument for a non-finite or degenerate shape (zero normal, u_axis parallel
/// to it, extent or size <= 0, resolution outside [1, 1024] (box: [1, 256]), radius <= 0,
/// subdivisions outside [0, 6]).
[[nodiscard]] TriMesh seed_mesh(const SeedShape& seed);

/// A rectangle seed through `point`, perpendicular to the local flow there (so that
/// streamlines cross it at right angles, as the paper asks), the largest square centred
/// at `point` in that plane whose corners stay inside `box`, with `resolution` quads per
/// side (the square's rotation in the plane is searched at 1/4 degree steps). Throws
/// std::invalid_argument when the flow at `point` is zero or not finite, `point` is
/// outside `box` or on its boundary (no room), or `resolution` is outside [1, 1024].
[[nodiscard]] SeedShape seed_through(const VelocityField& v, const glm::dvec3& point, const Box& box, int resolution);

/// What happened to a vertex.
enum class VertexState : std::uint8_t {
  kMoving,      // advected every step
  kLeftDomain,  // reached the box: from then on moves along it with the flow's tangential part
                // (held where the flow leaves through the face; a seed vertex outside the box stays put)
  kStalled,     // at a critical point (speed at or below the threshold): held where it stopped
  kNonFinite,   // the field gave a NaN/Inf: held at its last finite position
};
[[nodiscard]] const char* to_string(VertexState s);

struct TimeSurfaceOptions {
  double dt = 0.05;        // time between two surfaces, > 0
  int steps = 16;          // surfaces after the seed, [1, 1024]
  int substeps = 4;        // RK4 steps per dt, [1, 1024]
  double max_edge = 0.05;  // world units: longer edges are swapped or split after each step, > 0
                           // (+inf: no refinement)
  // A vertex stalls where |v| <= stall_fraction * (largest |v| seen at the seed vertices
  // inside the box), [0, 1).
  double stall_fraction = 1e-6;
  // Refinement stops growing the mesh beyond this many vertices (and says so).
  int max_vertices = 1 << 20;
  friend bool operator==(const TimeSurfaceOptions&, const TimeSurfaceOptions&) = default;
};

/// Counts of what advection and refinement did.
struct TimeSurfaceReport {
  long splits = 0;
  long swaps = 0;
  long left_domain = 0;  // vertices in VertexState::kLeftDomain at the end
  long stalled = 0;
  long non_finite = 0;
  bool vertex_limit_reached = false;
  long vertices = 0;   // at the last step
  long triangles = 0;  // at the last step
};

/// Surfaces 0 (the seed) to K. Vertex v exists from step born[v] on; it has a position at
/// every step 0..K nevertheless: a vertex made by splitting an edge at step j is traced
/// backwards in time from there, so every surface and every closed volume can use the
/// topology of a later step.
struct TimeSurfaces {
  std::vector<std::vector<glm::dvec3>> positions;                    // [step][vertex], steps 0..K
  std::vector<std::vector<std::array<std::uint32_t, 3>>> triangles;  // [step]: that step's topology
  std::vector<int> born;                                             // [vertex]
  std::vector<VertexState> state;                                    // [vertex], at the end
  bool closed_seed = false;  // the seed was closed (a sphere or a box): every surface is closed
  double dt = 0.0;
  TimeSurfaceReport report;

  [[nodiscard]] int steps() const { return static_cast<int>(positions.size()) - 1; }
  /// Surface k with its own topology (only the vertices it uses are kept, in ascending
  /// order). Throws std::out_of_range unless 0 <= k <= K.
  [[nodiscard]] TriMesh surface(int k) const;
};

/// Advects `seed` through `v` inside `box`. Throws std::invalid_argument for bad options,
/// an empty seed, non-finite seed positions, triangle indices out of range, an empty or
/// non-finite box, or an empty `v`.
///
/// Each step moves every kMoving vertex by `substeps` RK4 steps (a vertex of the seed
/// outside the box starts kLeftDomain). Then, longest first, every edge longer than
/// max_edge is swapped when it is interior to two consistently wound triangles whose
/// other diagonal is shorter than max_edge and the swap folds nothing (both new triangles
/// non-degenerate, their normals agreeing with both old ones), else split: the new vertex
/// is the particle at the edge's midpoint one step earlier, advected to this step and
/// traced backwards to step 0. Passes repeat (at most 64 per step) until no edge is too
/// long or max_vertices is reached. Advection runs in parallel; the result does not
/// depend on the number of threads.
[[nodiscard]] TimeSurfaces advect_time_surfaces(const TriMesh& seed, const VelocityField& v, const Box& box,
                                                const TimeSurfaceOptions& opt, bool closed_seed = false);

/// The closed time volume between surfaces a and b (0 <= a < b <= K), with the topology
/// of step b: surface b as it faces, surface a reversed, and (for an open seed) the strip
/// the border sweeps through every step between them. Watertight by construction;
/// oriented so that its normals point out of the enclosed region when the seed's normal
/// points downstream (upstream: inside out, negative signed volume). Throws
/// std::out_of_range for bad a, b.
///
/// The border is the edges of step b's triangles that no other triangle shares; each
/// border edge i -> j gives, for s = a .. b-1, the quad i_s j_s j_{s+1} i_{s+1} (two
/// triangles, split along its shorter diagonal), with new vertices for the border at the
/// steps strictly between a and b. A closed surface (a sphere or box seed) has no border: the
/// result is the shell between surface a and surface b, also for a = 0. Vertices: those
/// step b uses at step b, then the same at step a, then the border rings.
[[nodiscard]] TriMesh closed_time_volume(const TimeSurfaces& ts, int a, int b);

/// Result of check_watertight().
struct WatertightReport {
  bool watertight = false;        // every edge used by exactly two triangles, in opposite directions
  long boundary_edges = 0;        // edges used once
  long non_manifold_edges = 0;    // edges used three times or more
  long misoriented_edges = 0;     // edges used twice in the same direction
  long degenerate_triangles = 0;  // repeated vertex index
  double signed_volume = 0.0;     // divergence theorem; > 0 for outward normals
  [[nodiscard]] std::string describe() const;
};
/// Throws std::invalid_argument for a triangle index out of range.
[[nodiscard]] WatertightReport check_watertight(const TriMesh& mesh);

/// Longest edge of a mesh, world units (0 for no triangles).
[[nodiscard]] double longest_edge(const TriMesh& mesh);

/// Every triangle split in four at its edges' midpoints, each midpoint shared by the
/// triangles of its edge: the same surface, with four times the triangles and edges half
/// as long. A watertight mesh stays watertight, with its orientation and signed volume.
/// Vertices: the mesh's, then one per edge in the order the triangles first reach it;
/// triangle t becomes 4t .. 4t + 3. Throws std::invalid_argument for a triangle index out
/// of range, or a mesh whose vertices plus three a triangle pass 32-bit indices.
[[nodiscard]] TriMesh subdivide_midpoint(const TriMesh& mesh);

}  // namespace vlic::flow
