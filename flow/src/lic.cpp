#include "vlic/flow/lic.h"

#include "vlic/flow/field.h"
#include "vlic/flow/sampler.h"
#include "vlic/flow/streamline.h"

#include <tbb/blocked_range.h>
#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <cmath>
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
  VectorVolume masked;                   // only when a mask is given
  const VectorVolume* field = nullptr;

  explicit LicField(const LicInput& in) {
    field = in.field;
    if (in.mask) {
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
StreamlineStatus trace_points(const F& f, const glm::vec3& seed, int direction, int n,
                              const LicOptions& opt, std::vector<glm::vec3>& out, long& steps,
                              GoOn&& go_on = {}) {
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
        dir(*lf.field, max_speed(*in.field), opt.critical_speed_rel, in.voxel_scale),
        n(kernel_points(opt)) {}
  LicSetup(const LicSetup&) = delete;
  LicSetup& operator=(const LicSetup&) = delete;
};

}  // namespace

ScalarVolume lic_direct(const LicInput& in, const LicOptions& opt, const ProgressFn& progress,
                        LicStats* stats) {
  const LicSetup setup(in, opt);
  const DirectionField& dir = setup.dir;
  const int n = setup.n;
  const Dims d = in.field->dims();
  const ScalarVolume& noise = *in.noise;

  ScalarVolume out(d);
  Progress prog(progress, static_cast<double>(d.y) * d.z);
  std::atomic<long> total_steps{0};
  tbb::parallel_for(
      tbb::blocked_range2d<int>(0, d.z, 0, d.y), [&](const tbb::blocked_range2d<int>& r) {
        std::vector<glm::vec3> pts;
        long steps = 0;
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
        total_steps += steps;
        prog.add(static_cast<double>(r.rows().size()) * r.cols().size());
      });
  if (stats) {
    stats->streamlines = 2.0 * static_cast<double>(d.count());
    stats->steps = static_cast<double>(total_steps.load());
  }
  return out;
}

ScalarVolume lic_direct(const VectorVolume& field, const ScalarVolume& noise, const LicOptions& opt,
                        const ProgressFn& progress) {
  return lic_direct(LicInput{&field, &noise, nullptr, glm::vec3(1.0f)}, opt, progress);
}

ScalarVolume lic_fast(const LicInput& in, const LicOptions& opt, const ProgressFn& progress,
                      LicStats* stats) {
  const LicSetup setup(in, opt);
  const DirectionField& dir = setup.dir;
  const int n = setup.n;
  const Dims d = in.field->dims();
  const ScalarVolume& noise = *in.noise;
  const int m = n + static_cast<int>(std::lround(opt.extension * n));  // points per side
  const int B = opt.block_voxels;
  const int bx = (d.x + B - 1) / B, by = (d.y + B - 1) / B, bz = (d.z + B - 1) / B;
  const long blocks = static_cast<long>(bx) * by * bz;

  ScalarVolume out(d);
  std::vector<int> hits_all(d.count(), 0);
  std::vector<float> weight_all(d.count(), 0.0f);
  Progress prog(progress, static_cast<double>(blocks));
  std::atomic<long> total_lines{0}, total_steps{0};

  tbb::parallel_for(tbb::blocked_range<long>(0, blocks, 1), [&](const tbb::blocked_range<long>& r) {
    std::vector<glm::vec3> fwd, bwd, line;
    std::vector<float> t;
    for (long b = r.begin(); b != r.end(); ++b) {
      const int i0 = static_cast<int>(b % bx) * B, j0 = static_cast<int>((b / bx) % by) * B,
                k0 = static_cast<int>(b / (static_cast<long>(bx) * by)) * B;
      const int i1 = std::min(i0 + B, d.x), j1 = std::min(j0 + B, d.y), k1 = std::min(k0 + B, d.z);
      auto in_block = [&](int i, int j, int k) {
        return i >= i0 && i < i1 && j >= j0 && j < j1 && k >= k0 && k < k1;
      };
      long lines = 0, steps = 0;
      for (int k = k0; k < k1; ++k) {
        for (int j = j0; j < j1; ++j) {
          for (int i = i0; i < i1; ++i) {
            const std::size_t vi = out.index(i, j, k);
            if (in.mask && !in.mask->values()[vi]) continue;
            if (hits_all[vi] >= opt.min_hits) continue;
            const glm::vec3 seed(i, j, k);
            // Once a line has been outside the block for n + 1 points, no kernel centred
            // inside it can use what follows: stop there (unless it comes back sooner).
            int outside = 0;
            auto go_on = [&](const glm::vec3& p) {
              const bool inside = in_block(static_cast<int>(std::lround(p.x)), static_cast<int>(std::lround(p.y)),
                                       static_cast<int>(std::lround(p.z)));
              outside = inside ? 0 : outside + 1;
              return outside <= n;
            };
            const StreamlineStatus sf = trace_points(dir, seed, +1, m, opt, fwd, steps, go_on);
            outside = 0;
            const StreamlineStatus sb = trace_points(dir, seed, -1, m, opt, bwd, steps, go_on);
            ++lines;
            // The whole line, backward end first; the seed sits at index nb.
            const int nb = static_cast<int>(bwd.size()), nf = static_cast<int>(fwd.size());
            line.assign(bwd.rbegin(), bwd.rend());
            line.push_back(seed);
            line.insert(line.end(), fwd.begin(), fwd.end());
            t.resize(line.size());
            for (std::size_t q = 0; q < line.size(); ++q) t[q] = sample_trilinear(noise, line[q]);
            // A kernel cut short by the traced length (not by a real end of the streamline)
            // would bias the value: such points deposit nothing.
            const bool back_real_end = sb != StreamlineStatus::kOk;
            const bool front_real_end = sf != StreamlineStatus::kOk;
            const int last = nb + nf;
            // Running box sum over [q - n, q + n] clipped to [0, last].
            double sum = 0.0;
            int lo = 0, hi = -1;
            for (int q = 0; q <= last; ++q) {
              const int want_lo = std::max(0, q - n), want_hi = std::min(last, q + n);
              while (hi < want_hi) sum += t[++hi];
              while (lo < want_lo) sum -= t[lo++];
              const bool full_back = q - n >= 0 || back_real_end;
              const bool full_front = q + n <= last || front_real_end;
              if (!full_back || !full_front) continue;
              const glm::vec3& p = line[q];
              const int vi2 = static_cast<int>(std::lround(p.x)), vj = static_cast<int>(std::lround(p.y)),
                        vk = static_cast<int>(std::lround(p.z));
              if (!in_block(vi2, vj, vk)) continue;
              const std::size_t o = out.index(vi2, vj, vk);
              if (in.mask && !in.mask->values()[o]) continue;
              // Weight by nearness to the voxel centre (a tent, 1 at the centre, 0 at the
              // voxel's faces): the value was computed up to half a voxel away, and the
              // weight keeps that offset's error small. The seed itself has weight 1.
              const float w = (1.0f - 2.0f * std::abs(p.x - vi2)) * (1.0f - 2.0f * std::abs(p.y - vj)) *
                              (1.0f - 2.0f * std::abs(p.z - vk));
              if (!(w > 0.0f)) continue;
              out.values()[o] += w * static_cast<float>(sum / (hi - lo + 1));
              weight_all[o] += w;
              ++hits_all[o];
            }
          }
        }
      }
      for (int k = k0; k < k1; ++k)
        for (int j = j0; j < j1; ++j)
          for (int i = i0; i < i1; ++i) {
            const std::size_t o = out.index(i, j, k);
            if (weight_all[o] > 0.0f) out.values()[o] /= weight_all[o];
          }
      total_lines += lines;
      total_steps += steps;
      prog.add(1.0);
    }
  });
  if (stats) {
    stats->streamlines = static_cast<double>(total_lines.load());
    stats->steps = static_cast<double>(total_steps.load());
    long mn = 1L << 40;
    double sum = 0;
    for (std::size_t o = 0; o < hits_all.size(); ++o) {
      if (in.mask && !in.mask->values()[o]) continue;
      mn = std::min<long>(mn, hits_all[o]);
      sum += hits_all[o];
    }
    stats->min_hits = static_cast<double>(mn == (1L << 40) ? 0 : mn);
    stats->mean_hits = sum / static_cast<double>(std::max<std::size_t>(1, hits_all.size()));
  }
  return out;
}

}  // namespace vlic::flow
