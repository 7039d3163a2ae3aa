#include "vlic/flow/lic.h"

#include "vlic/flow/field.h"
#include "vlic/flow/internal/lanes.h"
#include "vlic/flow/sampler.h"
#include "vlic/flow/streamline.h"

#include <tbb/blocked_range.h>
#include <tbb/blocked_range2d.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <iterator>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <string>

namespace vlic::flow {

void check_lic_options(const LicOptions& opt) {
  auto bad = [](const std::string& what) { throw std::invalid_argument("lic." + what); };
  if (!(opt.length_voxels > 0.0f && opt.length_voxels <= 512.0f)) {
    bad("length_voxels is " + std::to_string(opt.length_voxels) + ", must be in (0, 512]");
  }
  if (!(opt.step_voxels > 0.0f && opt.step_voxels <= 4.0f)) {
    bad("step_voxels is " + std::to_string(opt.step_voxels) + ", must be in (0, 4]");
  }
  if (!(opt.critical_speed_rel >= 0.0f && opt.critical_speed_rel < 1.0f)) {
    bad("critical_speed_rel must be in [0, 1)");
  }
  if (opt.length_voxels / opt.step_voxels > 4096.0f) {
    bad("length_voxels / step_voxels is " + std::to_string(opt.length_voxels / opt.step_voxels) +
        ", must be at most 4096 samples per side");
  }
  if (opt.min_hits < 1 || opt.min_hits > 64) bad("min_hits must be in [1, 64]");
  if (!(opt.extension >= 0.0f && opt.extension <= 64.0f)) bad("extension must be in [0, 64]");
  if (opt.block_voxels < 8 || opt.block_voxels > 256) bad("block_voxels must be in [8, 256]");
  if (opt.deposit != FastDeposit::kNearest && opt.deposit != FastDeposit::kGradient) {
    bad("deposit must be nearest or gradient");
  }
  const auto& d = opt.dp54;
  if (!(d.atol > 0 && d.rtol >= 0 && d.h_min > 0 && d.h_max >= d.h_min && d.h_init > 0)) {
    bad("dp54: need atol > 0, rtol >= 0, 0 < h_min <= h_max, h_init > 0");
  }
}

namespace {

// The direction field a LIC integrates: the sampled field with the mask applied (a
// masked voxel's vector counts as zero, so trilinear samples fade to the critical-point
// threshold at the VOI's border and streamlines stop there).
struct LicField {
  VectorVolume masked;  // only when a mask is given
  const VectorVolume* field = nullptr;

  explicit LicField(const LicInput& in) {
    field = in.field;
    if (in.mask && !in.field_masked) {
      masked = *in.field;
      const auto& m = in.mask->values();
      for (std::size_t i = 0; i < m.size(); ++i) {
        if (!m[i]) masked.values()[i] = glm::vec3(0.0f);
      }
      field = &masked;
    }
  }
};

void check_input(const LicInput& in, const LicOptions& opt) {
  check_lic_options(opt);
  if (!in.field || !in.noise) throw std::invalid_argument("lic: field and noise are required");
  if (!(in.field->dims() == in.noise->dims())) {
    throw std::invalid_argument("lic: field and noise volumes differ in size");
  }
  if (in.mask && !(in.mask->dims() == in.field->dims())) {
    throw std::invalid_argument("lic: mask and field volumes differ in size");
  }
  const glm::vec3 s = in.voxel_scale;
  if (!(std::isfinite(s.x) && std::isfinite(s.y) && std::isfinite(s.z) && s.x > 0 && s.y > 0 && s.z > 0)) {
    throw std::invalid_argument("lic: voxel_scale must be finite and positive");
  }
  if (!(std::isfinite(in.field_scale) && in.field_scale >= 0.0f)) {
    throw std::invalid_argument("lic: field_scale must be finite and not negative");
  }
}

int kernel_points(const LicOptions& opt) {
  return std::max(1, static_cast<int>(std::lround(opt.length_voxels / opt.step_voxels)));
}

class Progress {
 public:
  Progress(const ProgressFn& fn, double total) : fn_(fn), total_(total) {}
  void add(double n) {
    const double d = done_.fetch_add(n) + n;
    if (fn_) {
      std::lock_guard lock(mutex_);
      fn_(std::min(1.0, d / total_));
    }
  }

 private:
  const ProgressFn& fn_;
  double total_;
  std::atomic<double> done_{0.0};
  std::mutex mutex_;
};

struct AlwaysGoOn {
  bool operator()(const glm::vec3&) const { return true; }
};

// Points along the streamline through `seed` in one direction: up to `n` points at
// spacing h (not counting the seed), by RK4 or DP5(4), while `go_on(point)` holds.
// Returns the status at the end (kOk also when go_on stopped it).
template <class F, class GoOn = AlwaysGoOn>
StreamlineStatus trace_points(const F& f, const glm::vec3& seed, int direction, int n, const LicOptions& opt,
                              std::vector<glm::vec3>& out, long& steps, GoOn&& go_on = {}) {
  out.clear();
  if (opt.integrator == Integrator::kRk4) {
    glm::vec3 p = seed;
    const float h = direction * opt.step_voxels;
    for (int s = 0; s < n; ++s) {
      const StreamlineStatus st = rk4_step(f, p, h);
      ++steps;
      if (st != StreamlineStatus::kOk) return st;
      out.push_back(p);
      if (!go_on(p)) return StreamlineStatus::kOk;
    }
    return StreamlineStatus::kOk;
  }
  StreamlineOptions so;
  so.step_voxels = opt.step_voxels;
  so.length_voxels = n * opt.step_voxels;
  so.integrator = Integrator::kDp54;
  so.dp54 = opt.dp54;
  // A LIC needs n points; where the controller crawls (next to a critical point) stop
  // after a bounded budget rather than spend 1e5 steps on one voxel.
  so.max_steps = 8 * n + 64;
  const auto line = trace(f, seed, direction, so);
  out.assign(line.points.begin() + 1, line.points.end());
  for (std::size_t q = 0; q < out.size(); ++q) {
    if (!go_on(out[q])) {
      out.resize(q + 1);
      return StreamlineStatus::kOk;
    }
  }
  steps += line.evaluations / 6;
  return line.status;
}

const LicInput& checked(const LicInput& in, const LicOptions& opt) {
  check_input(in, opt);
  return in;
}

// What both LIC methods start from: the checked input, the masked field, its direction
// field and the kernel's points per side. Pinned: `dir` points into `lf`.
struct LicSetup {
  LicField lf;
  DirectionField dir;
  int n;
  LicSetup(const LicInput& in, const LicOptions& opt)
      : lf(checked(in, opt)),
        dir(*lf.field, in.field_scale > 0.0f ? in.field_scale : max_speed(*in.field), opt.critical_speed_rel,
            in.voxel_scale),
        n(kernel_points(opt)) {}
  LicSetup(const LicSetup&) = delete;
  LicSetup& operator=(const LicSetup&) = delete;
};

// Direct LIC of the rows (j, k) of `r` by RK4, kRk4Lanes voxels at a time in lock-step:
// each lane traces its voxel's n points forward, then n backward, and then takes the next
// voxel of the rows. A lane sums in the order of the one-voxel loop (seed, forward points,
// backward points) and rk4_lanes_step computes what rk4_step does, so the result has the
// same bits as tracing one voxel at a time.
void direct_rows_rk4(const DirectionField& dir, const ScalarVolume& noise, const ByteVolume* mask, int n, float h,
                     const tbb::blocked_range2d<int>& r, ScalarVolume& out, long& steps) {
  constexpr int N = kRk4Lanes;
  const int nx = noise.dims().x;
  const int rows_j = static_cast<int>(r.cols().size());
  const long total = static_cast<long>(r.rows().size()) * rows_j * nx;
  long next = 0;  // the next voxel of the rows, k outer, then j, then i
  struct Lane {
    std::size_t voxel;
    glm::vec3 seed;
    float sum;
    int count, sign, taken;
  };
  Lane lane[N];
  glm::vec3 p[N];
  float hs[N];
  StreamlineStatus st[N];
  unsigned active = 0;
  auto start = [&](int l) {
    while (next < total) {
      const long v = next++;
      const long row = v / nx;
      const int i = static_cast<int>(v % nx), j = r.cols().begin() + static_cast<int>(row % rows_j),
                k = r.rows().begin() + static_cast<int>(row / rows_j);
      const std::size_t o = out.index(i, j, k);
      if (mask && !mask->values()[o]) {
        out.values()[o] = 0.0f;
        continue;
      }
      lane[l] = {o, glm::vec3(i, j, k), noise.values()[o], 1, +1, 0};
      p[l] = lane[l].seed;
      hs[l] = h;
      active |= 1u << l;
      return;
    }
    p[l] = glm::vec3(0.0f);  // idle: any finite point, no step
    hs[l] = 0.0f;
    active &= ~(1u << l);
  };
  for (int l = 0; l < N; ++l) start(l);
  float t[N];
  while (active) {
    rk4_lanes_step(dir, p, hs, st);
    internal::sample_trilinear_lanes(noise, p, t);
    for (int l = 0; l < N; ++l) {
      if (!(active >> l & 1u)) continue;
      Lane& a = lane[l];
      ++steps;
      bool end = st[l] != StreamlineStatus::kOk;
      if (!end) {
        a.sum += t[l];
        ++a.count;
        end = ++a.taken == n;
      }
      if (!end) continue;
      if (a.sign > 0) {
        a.sign = -1;
        a.taken = 0;
        p[l] = a.seed;
        hs[l] = -h;
      } else {
        out.values()[a.voxel] = a.sum / static_cast<float>(a.count);
        start(l);
      }
    }
  }
}

using internal::nearest;

// A box of voxels [i0, i1) x [j0, j1) x [k0, k1).
struct Box {
  int i0, j0, k0, i1, j1, k1;
  [[nodiscard]] bool contains(int i, int j, int k) const {
    return i >= i0 && i < i1 && j >= j0 && j < j1 && k >= k0 && k < k1;
  }
  [[nodiscard]] long count() const { return static_cast<long>(i1 - i0) * (j1 - j0) * (k1 - k0); }
  [[nodiscard]] internal::LaneBox lanes() const { return {i0, j0, k0, i1, j1, k1}; }
};

// The seeds of one FastLIC block for kRk4Lanes lanes. The block is cut into octants, each
// scanned x-fastest by its own cursor, and lane l takes the next wanted voxel of octant l,
// so that the lanes' seeds lie far apart (neighbouring seeds would trace nearly the same
// line). A lane whose octant is done shares the cursor of the octant with the most voxels
// left (the first such). Deterministic: the order depends only on the calls.
class SeedCursors {
 public:
  static_assert(kRk4Lanes == 8, "one octant per lane");

  explicit SeedCursors(const Box& b) {
    const int im = b.i0 + (b.i1 - b.i0) / 2, jm = b.j0 + (b.j1 - b.j0) / 2, km = b.k0 + (b.k1 - b.k0) / 2;
    for (int o = 0; o < 8; ++o) {
      Box& c = oct_[o].box;
      c.i0 = o & 1 ? im : b.i0, c.i1 = o & 1 ? b.i1 : im;
      c.j0 = o & 2 ? jm : b.j0, c.j1 = o & 2 ? b.j1 : jm;
      c.k0 = o & 4 ? km : b.k0, c.k1 = o & 4 ? b.k1 : km;
      oct_[o].size = c.count();
      oct_[o].at = {c.i0, c.j0, c.k0};
    }
  }

  // The next voxel for `lane` for which wants(i, j, k) holds; false when none is left.
  template <class Wants>
  bool next(int lane, Wants&& wants, glm::ivec3& v) {
    int o = lane;
    for (;;) {
      Octant& c = oct_[o];
      while (c.taken < c.size) {
        v = c.at;
        ++c.taken;
        if (++c.at.x == c.box.i1) {  // x fastest, then y, then z
          c.at.x = c.box.i0;
          if (++c.at.y == c.box.j1) c.at.y = c.box.j0, ++c.at.z;
        }
        if (wants(v.x, v.y, v.z)) return true;
      }
      long most = 0;
      o = -1;
      for (int a = 0; a < 8; ++a) {
        if (oct_[a].size - oct_[a].taken > most) most = oct_[a].size - oct_[a].taken, o = a;
      }
      if (o < 0) return false;
    }
  }

 private:
  struct Octant {
    Box box{};
    glm::ivec3 at{0};  // the cursor
    long taken = 0, size = 0;
  };
  Octant oct_[8];
};

// What FastLIC accumulates per voxel of a block.
struct Deposits {
  float sum = 0.0f;     // weighted sum of the values deposited (FastDeposit)
  float weight = 0.0f;  // sum of the weights
  int hits = 0;         // deposits
};

// A point of a long streamline, as the deposit needs it.
struct LinePoint {
  glm::vec3 p;
  float t;                             // the noise at p
  glm::vec3 g;                         // its gradient (FastDeposit::kGradient only)
  int voxel;                           // local index of the nearest voxel, kOutside or kMasked
  float w;                             // tent weight at that voxel
  static constexpr int kOutside = -1;  // nearest voxel outside the block
  static constexpr int kMasked = -2;   // nearest voxel in the block, outside the VOI
};

// One FastLIC block: its box, its accumulators (block-local, so that the deposits of a
// line stay within a few pages) and the deposit of a long streamline.
struct FastBlock {
  const ScalarVolume& noise;
  const ByteVolume* mask;
  int n;  // kernel points per side
  FastDeposit deposit;
  Box box;
  std::vector<Deposits>& acc;   // box.count() entries, x-fastest over the box
  const std::uint8_t* voi;      // the mask over the box, like acc; null without a mask
  std::uint8_t* claimed;        // like acc: a traced line will deposit there (fast_block_rk4)
  std::vector<LinePoint> line;  // scratch of fast_block_serial

  [[nodiscard]] bool contains_nearest(const glm::vec3& p) const {
    return box.contains(nearest(p.x), nearest(p.y), nearest(p.z));
  }
  [[nodiscard]] std::size_t local(int i, int j, int k) const {
    return (static_cast<std::size_t>(k - box.k0) * (box.j1 - box.j0) + (j - box.j0)) * (box.i1 - box.i0) + (i - box.i0);
  }
  [[nodiscard]] bool masked(int i, int j, int k) const { return mask && !mask->values()[noise.index(i, j, k)]; }

  // Sets q.voxel from the nearest voxel of a located point (-1 outside the block), and
  // q.w. The weight is by nearness to the voxel centre (a tent, 1 at the centre, 0 at the
  // voxel's faces): the value was computed up to half a voxel away, and the weight keeps
  // that offset's error small. The seed itself has weight 1.
  void set_voxel(LinePoint& q, int voxel, float w) const {
    static_assert(LinePoint::kOutside == -1, "internal::locate's 'outside'");
    q.voxel = voxel >= 0 && voi && !voi[voxel] ? LinePoint::kMasked : voxel;
    q.w = w;
  }
  // Sets q.t (and q.g for the gradient deposit) from q.p.
  void sample(LinePoint& q) const {
    q.t = deposit == FastDeposit::kGradient ? internal::sample_trilinear_gradient(noise, q.p, q.g)
                                            : sample_trilinear(noise, q.p);
  }
  // Sets q.voxel and q.w from q.p.
  void locate(LinePoint& q) const {
    float w = 0.0f;
    const int v = internal::locate(box.lanes(), q.p, w);
    set_voxel(q, v, w);
  }

  // The streamline pts[0..last], backward end first, sampled and located (t, g, voxel
  // and w set). A running box sum along it gives the LIC at every point whose full kernel
  // lies on the line, or is cut by a real end of the streamline (back_real_end at pts[0],
  // front_real_end at pts[last]); each such value is added, weighted as `deposit` says,
  // to the nearest voxel when that lies in the block and the VOI.
  void deposit_line(const LinePoint* pts, int last, bool back_real_end, bool front_real_end) {
    Deposits* a = acc.data();
    const bool gradient = deposit == FastDeposit::kGradient;
    // Running box sums over [q - n, q + n] clipped to [0, last]: of the noise, and for the
    // gradient deposit of its gradient.
    double sum = 0.0;
    glm::vec3 gsum(0.0f);
    int lo = 0, hi = -1;
    const int full = 2 * n + 1;
    const double inv_full = 1.0 / full;  // most kernels are whole: no division for them
    for (int q = 0; q <= last; ++q) {
      const int want_lo = std::max(0, q - n), want_hi = std::min(last, q + n);
      while (hi < want_hi) {
        sum += pts[++hi].t;
        if (gradient) gsum += pts[hi].g;
      }
      while (lo < want_lo) {
        sum -= pts[lo].t;
        if (gradient) gsum -= pts[lo].g;
        ++lo;
      }
      // A kernel cut short by the traced length (not by a real end of the streamline)
      // would bias the value: such points deposit nothing.
      const bool full_back = q - n >= 0 || back_real_end;
      const bool full_front = q + n <= last || front_real_end;
      if (!full_back || !full_front) continue;
      const LinePoint& pt = pts[q];
      if (pt.voxel < 0) continue;
      const int count = hi - lo + 1;
      const double scale = count == full ? inv_full : 1.0 / count;
      float value = static_cast<float>(sum * scale), w = pt.w;
      if (gradient) {
        // The offset to the voxel centre, and the sum moved there to first order.
        const glm::vec3 off = glm::vec3(nearest(pt.p.x), nearest(pt.p.y), nearest(pt.p.z)) - pt.p;
        value += glm::dot(gsum, off) * static_cast<float>(scale);
        const float r2 = glm::dot(off, off);
        w = 1.0f / (1e-4f + r2 * std::sqrt(r2));
      } else if (!(w > 0.0f)) {
        continue;
      }
      Deposits& d = a[pt.voxel];
      d.sum += w * value;
      d.weight += w;
      ++d.hits;
    }
  }

  // Writes the weighted means into `out`; adds the hits of voxels inside the VOI to
  // `hits` and lowers `min_hits` to their fewest.
  void finish(ScalarVolume& out, long& hits, long& min_hits) const {
    for (int k = box.k0; k < box.k1; ++k)
      for (int j = box.j0; j < box.j1; ++j)
        for (int i = box.i0; i < box.i1; ++i) {
          const Deposits& d = acc[local(i, j, k)];
          out.at(i, j, k) = d.weight > 0.0f ? d.sum / d.weight : 0.0f;
          if (masked(i, j, k)) continue;
          hits += d.hits;
          min_hits = std::min<long>(min_hits, d.hits);
        }
  }
};

// FastLIC of one block by RK4 in lock-step lanes. Each lane takes a seed from its octant
// (SeedCursors), traces up to m points forward, then up to m backward, stopping a side once
// it has been outside the block for n + 1 points (no kernel centred inside can use what
// follows), and deposits the line as soon as it is complete. Where several lanes complete
// in one step they deposit in lane order, so the result depends only on the block.
//
// A line deposits only when it is complete, so the seeds would not see the voxels that the
// lines still in flight are about to cover and would start lines beside them. Each traced
// point therefore claims its voxel when it is sure to deposit there: it lies in the block
// and at most m - n points from the seed, so that n points of kernel follow it on its side
// (the side ends later, or at a real end, or n + 1 points outside the block) and n precede
// it (the seed's other side is traced next and ends the same ways). The first pass seeds
// only unclaimed voxels; a second pass, once every lane is idle, seeds whatever still has
// fewer than min_hits hits (points of weight 0, min_hits above 1).
void fast_block_rk4(const DirectionField& dir, FastBlock& blk, int m, int min_hits, float h, long& lines, long& steps) {
  constexpr int N = kRk4Lanes;
  const int claim_until = m - blk.n;
  int pass = 0;
  auto wants = [&](int i, int j, int k) {
    const std::size_t v = blk.local(i, j, k);
    return !blk.masked(i, j, k) && blk.acc[v].hits < min_hits && (pass > 0 || !blk.claimed[v]);
  };
  // A lane's line lives in buf: the seed at index m, forward point s at m + s, backward
  // point s at m - s; so the line, backward end first, is buf[m - nb .. m + nf].
  struct Lane {
    std::vector<LinePoint> buf;
    int nf = 0, nb = 0;
    StreamlineStatus sf = StreamlineStatus::kOk;
    int sign = 0;  // +1 forward, -1 backward
    int outside = 0;
  };
  Lane lane[N];
  glm::vec3 p[N];
  float hs[N], t[N], w[N];
  glm::vec3 g[N];
  std::fill(std::begin(g), std::end(g), glm::vec3(0.0f));  // set by the gradient deposit only
  int voxel[N];
  StreamlineStatus st[N];
  unsigned active = 0;
  const internal::LaneBox lb = blk.box.lanes();
  auto claim = [&](const LinePoint& q) {
    if (q.voxel >= 0) blk.claimed[q.voxel] = 1;
  };
  for (; pass < 2; ++pass) {
    SeedCursors seeds(blk.box);
    auto start = [&](int l) {
      glm::ivec3 v;
      if (seeds.next(l, wants, v)) {
        Lane& a = lane[l];
        a.buf.resize(static_cast<std::size_t>(2 * m + 1));
        LinePoint& s0 = a.buf[static_cast<std::size_t>(m)];
        s0.p = glm::vec3(v);
        blk.sample(s0);
        blk.locate(s0);
        claim(s0);
        a.nf = a.nb = 0;
        a.sign = +1;
        a.outside = 0;
        p[l] = s0.p;
        hs[l] = h;
        active |= 1u << l;
      } else {
        p[l] = glm::vec3(0.0f);  // idle: any finite point, no step
        hs[l] = 0.0f;
        active &= ~(1u << l);
      }
    };
    for (int l = 0; l < N; ++l) start(l);
    while (active) {
      rk4_lanes_step(dir, p, hs, st);
      if (blk.deposit == FastDeposit::kGradient) {
        internal::sample_trilinear_gradient_lanes(blk.noise, p, t, g);
      } else {
        internal::sample_trilinear_lanes(blk.noise, p, t);
      }
      internal::locate_lanes(lb, p, voxel, w);
      for (int l = 0; l < N; ++l) {
        if (!(active >> l & 1u)) continue;
        Lane& a = lane[l];
        ++steps;
        const StreamlineStatus end_status = st[l];
        bool end = end_status != StreamlineStatus::kOk;
        if (!end) {
          int& count = a.sign > 0 ? a.nf : a.nb;
          ++count;
          LinePoint& q = a.buf[static_cast<std::size_t>(m + a.sign * count)];
          q.p = p[l];
          q.t = t[l];
          q.g = g[l];
          blk.set_voxel(q, voxel[l], w[l]);
          if (count <= claim_until) claim(q);
          a.outside = q.voxel == LinePoint::kOutside ? a.outside + 1 : 0;
          end = a.outside > blk.n || count == m;
        }
        if (!end) continue;
        if (a.sign > 0) {
          a.sf = end_status;
          a.sign = -1;
          a.outside = 0;
          p[l] = a.buf[static_cast<std::size_t>(m)].p;
          hs[l] = -h;
        } else {
          blk.deposit_line(&a.buf[static_cast<std::size_t>(m - a.nb)], a.nb + a.nf, end_status != StreamlineStatus::kOk,
                           a.sf != StreamlineStatus::kOk);
          ++lines;
          start(l);
        }
      }
    }
  }
}

// FastLIC of one block with any integrator, one streamline at a time, voxels in
// x-fastest order (DP5(4) has no lane version).
void fast_block_serial(const DirectionField& dir, FastBlock& blk, int m, const LicOptions& opt, long& lines,
                       long& steps) {
  std::vector<glm::vec3> fwd, bwd;
  const Box& b = blk.box;
  for (int k = b.k0; k < b.k1; ++k) {
    for (int j = b.j0; j < b.j1; ++j) {
      for (int i = b.i0; i < b.i1; ++i) {
        if (blk.masked(i, j, k) || blk.acc[blk.local(i, j, k)].hits >= opt.min_hits) continue;
        const glm::vec3 seed(i, j, k);
        // Once a line has been outside the block for n + 1 points, no kernel centred
        // inside it can use what follows: stop there (unless it comes back sooner).
        int outside = 0;
        auto go_on = [&](const glm::vec3& p) {
          outside = blk.contains_nearest(p) ? 0 : outside + 1;
          return outside <= blk.n;
        };
        const StreamlineStatus sf = trace_points(dir, seed, +1, m, opt, fwd, steps, go_on);
        outside = 0;
        const StreamlineStatus sb = trace_points(dir, seed, -1, m, opt, bwd, steps, go_on);
        ++lines;
        // The line, backward end first, as fast_block_rk4 builds it.
        blk.line.clear();
        for (auto q = bwd.rbegin(); q != bwd.rend(); ++q) blk.line.push_back({*q});
        blk.line.push_back({seed});
        for (const glm::vec3& q : fwd) blk.line.push_back({q});
        for (LinePoint& q : blk.line) {
          blk.sample(q);
          blk.locate(q);
        }
        blk.deposit_line(blk.line.data(), static_cast<int>(blk.line.size()) - 1, sb != StreamlineStatus::kOk,
                         sf != StreamlineStatus::kOk);
      }
    }
  }
}

// lic_direct of the planes [k0, k1) into `out`.
void direct_planes(const LicInput& in, const LicOptions& opt, int k0, int k1, ScalarVolume& out,
                   const ProgressFn& progress, LicStats* stats) {
  const LicSetup setup(in, opt);
  const DirectionField& dir = setup.dir;
  const int n = setup.n;
  const Dims d = in.field->dims();
  const ScalarVolume& noise = *in.noise;

  Progress prog(progress, static_cast<double>(d.y) * (k1 - k0));
  std::atomic<long> total_steps{0};
  tbb::parallel_for(tbb::blocked_range2d<int>(k0, k1, 0, d.y), [&](const tbb::blocked_range2d<int>& r) {
    long steps = 0;
    if (opt.integrator == Integrator::kRk4) {
      direct_rows_rk4(dir, noise, in.mask, n, opt.step_voxels, r, out, steps);
    } else {
      std::vector<glm::vec3> pts;
      for (int k = r.rows().begin(); k != r.rows().end(); ++k) {
        for (int j = r.cols().begin(); j != r.cols().end(); ++j) {
          for (int i = 0; i < d.x; ++i) {
            if (in.mask && !in.mask->at(i, j, k)) {
              out.at(i, j, k) = 0.0f;
              continue;
            }
            const glm::vec3 seed(i, j, k);
            float sum = noise.at(i, j, k);
            int count = 1;
            for (const int sign : {1, -1}) {
              (void)trace_points(dir, seed, sign, n, opt, pts, steps);
              for (const auto& p : pts) sum += sample_trilinear(noise, p);
              count += static_cast<int>(pts.size());
            }
            out.at(i, j, k) = sum / static_cast<float>(count);
          }
        }
      }
    }
    total_steps += steps;
    prog.add(static_cast<double>(r.rows().size()) * r.cols().size());
  });
  if (stats) {
    stats->streamlines = 2.0 * static_cast<double>(d.x) * d.y * (k1 - k0);
    stats->steps = static_cast<double>(total_steps.load());
  }
}

// lic_fast of the planes [k0, k1) into `out` (k0 and k1 on block boundaries, or k1 = d.z).
void fast_planes(const LicInput& in, const LicOptions& opt, int k0, int k1, ScalarVolume& out,
                 const ProgressFn& progress, LicStats* stats) {
  const LicSetup setup(in, opt);
  const DirectionField& dir = setup.dir;
  const int n = setup.n;
  const Dims d = in.field->dims();
  const int m = n + static_cast<int>(std::lround(opt.extension * n));  // points per side
  const int B = opt.block_voxels;
  const int bx = (d.x + B - 1) / B, by = (d.y + B - 1) / B, bz0 = k0 / B, bz = (k1 - k0 + B - 1) / B;
  const long blocks = static_cast<long>(bx) * by * bz;

  Progress prog(progress, static_cast<double>(blocks));
  std::atomic<long> total_lines{0}, total_steps{0}, total_hits{0}, fewest_hits{std::numeric_limits<long>::max()};
  // Each thread reuses one set of accumulators (and of VOI flags) for the blocks it takes.
  struct Scratch {
    std::vector<Deposits> acc;
    std::vector<std::uint8_t> voi;
    std::vector<std::uint8_t> claimed;
  };
  tbb::enumerable_thread_specific<Scratch> scratch;

  tbb::parallel_for(tbb::blocked_range<long>(0, blocks, 1), [&](const tbb::blocked_range<long>& r) {
    Scratch& sc = scratch.local();
    for (long b = r.begin(); b != r.end(); ++b) {
      const int i0 = static_cast<int>(b % bx) * B, j0 = static_cast<int>((b / bx) % by) * B,
                kb = (bz0 + static_cast<int>(b / (static_cast<long>(bx) * by))) * B;
      const Box box{i0, j0, kb, std::min(i0 + B, d.x), std::min(j0 + B, d.y), std::min(kb + B, d.z)};
      sc.acc.assign(static_cast<std::size_t>(box.count()), Deposits{});
      sc.claimed.assign(static_cast<std::size_t>(box.count()), 0);
      if (in.mask) {
        sc.voi.resize(static_cast<std::size_t>(box.count()));
        std::size_t q = 0;
        for (int k = box.k0; k < box.k1; ++k)
          for (int j = box.j0; j < box.j1; ++j)
            for (int i = box.i0; i < box.i1; ++i) sc.voi[q++] = in.mask->at(i, j, k) != 0;
      }
      FastBlock blk{*in.noise,         in.mask, n, opt.deposit, box, sc.acc, in.mask ? sc.voi.data() : nullptr,
                    sc.claimed.data(), {}};
      long lines = 0, steps = 0, hits = 0, fewest = std::numeric_limits<long>::max();
      if (opt.integrator == Integrator::kRk4) {
        fast_block_rk4(dir, blk, m, opt.min_hits, opt.step_voxels, lines, steps);
      } else {
        fast_block_serial(dir, blk, m, opt, lines, steps);
      }
      blk.finish(out, hits, fewest);
      total_lines += lines;
      total_steps += steps;
      total_hits += hits;
      long cur = fewest_hits.load();
      while (fewest < cur && !fewest_hits.compare_exchange_weak(cur, fewest)) {
      }
      prog.add(1.0);
    }
  });
  if (stats) {
    stats->streamlines = static_cast<double>(total_lines.load());
    stats->steps = static_cast<double>(total_steps.load());
    const long fewest = fewest_hits.load();
    stats->min_hits = static_cast<double>(fewest == std::numeric_limits<long>::max() ? 0 : fewest);
    // Over the voxels of the planes that can have hits: those in the mask (all without one).
    const std::size_t plane = static_cast<std::size_t>(d.x) * d.y;
    std::size_t in_mask = plane * (k1 - k0);
    if (in.mask) {
      const std::uint8_t* first = in.mask->data() + plane * k0;
      in_mask = static_cast<std::size_t>(
          std::count_if(first, first + plane * (k1 - k0), [](std::uint8_t v) { return v != 0; }));
    }
    stats->mean_hits = in_mask ? static_cast<double>(total_hits.load()) / static_cast<double>(in_mask) : 0.0;
  }
}

}  // namespace

ScalarVolume lic_direct(const LicInput& in, const LicOptions& opt, const ProgressFn& progress, LicStats* stats) {
  check_input(in, opt);
  ScalarVolume out(in.field->dims());
  direct_planes(in, opt, 0, out.dims().z, out, progress, stats);
  return out;
}

ScalarVolume lic_fast(const LicInput& in, const LicOptions& opt, const ProgressFn& progress, LicStats* stats) {
  check_input(in, opt);
  ScalarVolume out(in.field->dims());
  fast_planes(in, opt, 0, out.dims().z, out, progress, stats);
  return out;
}

ScalarVolume lic_direct(const VectorVolume& field, const ScalarVolume& noise, const LicOptions& opt,
                        const ProgressFn& progress) {
  return lic_direct(LicInput{&field, &noise, nullptr, glm::vec3(1.0f)}, opt, progress);
}

void lic_planes(const LicInput& in, const LicOptions& opt, bool fast, int k0, int k1, ScalarVolume& out,
                const ProgressFn& progress, LicStats* stats) {
  check_input(in, opt);
  const Dims d = in.field->dims();
  if (!(out.dims() == d)) throw std::invalid_argument("lic: the output volume differs from the field in size");
  if (k0 < 0 || k1 > d.z || k0 >= k1) {
    throw std::invalid_argument("lic: planes [" + std::to_string(k0) + ", " + std::to_string(k1) +
                                ") are not a range of the field's " + std::to_string(d.z));
  }
  if (fast && (k0 % opt.block_voxels != 0 || (k1 != d.z && k1 % opt.block_voxels != 0))) {
    throw std::invalid_argument("lic: FastLIC's planes [" + std::to_string(k0) + ", " + std::to_string(k1) +
                                ") do not start and end on its blocks of " + std::to_string(opt.block_voxels));
  }
  if (fast) {
    fast_planes(in, opt, k0, k1, out, progress, stats);
  } else {
    direct_planes(in, opt, k0, k1, out, progress, stats);
  }
}

int lic_reach_planes(const LicOptions& opt, bool fast) {
  check_lic_options(opt);
  const int n = kernel_points(opt);
  const int m = n + static_cast<int>(std::lround(opt.extension * n));  // as fast_planes computes it
  const double h = opt.step_voxels;
  const bool rk4 = opt.integrator == Integrator::kRk4;
  // A DP5(4) step lands h further along the line, but its output row has a negative
  // weight (sum of |b_i| 1.645): with loose error control a step may move 1.645 h.
  const double line = rk4 ? (!fast ? n * h : (n + 2) * h + 0.5) : 1.645 * (!fast ? n : m) * h;
  const double stages = rk4 ? h : 25.0 * h;
  return static_cast<int>(std::ceil(line + stages)) + 2;
}

}  // namespace vlic::flow
