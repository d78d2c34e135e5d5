// A crowd on an engine's job system: one compiled rig (`exo rig compile`) shared read-only by N
// instances, each playing one of the rig's animations from its own time offset, evaluated frame by
// frame on a small fork-join job system of the kind engines have, and timed.
//   crowd CHAR.exo [INSTANCES [FRAMES [THREADS [TIMINGS.csv]]]]   (defaults 100, 120, 2)
// Prints ms per frame (min, median, max) and an FNV-1a 64 checksum of every instance's final
// positions, which is the same on any number of threads; TIMINGS.csv gets `frame,ms` per frame.
//
// The work of a frame is split two ways on the same job system:
//  - over instances: one job per instance samples its animation (SamplingJob) and evaluates its
//    rig (EvaluateRig);
//  - over vertices: inside EvaluateRig every stage is a runtime job (exo/core/job.h) that is
//    validated once (Validate) and cut into slices [b, e) (Slice(b, e).Run()), each slice a chunk
//    of TaskRunner::ParallelFor. Those calls come from inside an instance's job and land on the same
//    job system, so the other threads take spans of a big mesh while they have nothing else to do.
// Nothing is allocated per frame: the instances are sized once, the job system's groups live on
// the callers' stacks.
#include <exo/core/parallel.h>
#include <exo/rig/rig_asset.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <iterator>
#include <mutex>
#include <span>
#include <string>
#include <thread>
#include <vector>

namespace {

// A fork-join job system: ParallelFor opens a group of chunks (on the caller's stack, linked into
// the system's list of open groups), the workers and the caller claim chunks from any open group,
// and a caller waiting for its group runs chunks of groups opened after it meanwhile, so a job may
// start jobs (nested ParallelFor) without ever blocking a thread the system needs, and a thread
// waiting inside an instance's frame never starts another instance's (the stack stays as deep as
// the nesting). One mutex guards the list and the counters; chunks run outside it.
class JobSystem final : public exo::core::TaskRunner {
 public:
  explicit JobSystem(int threads) {
    for (int i = 1; i < threads; ++i) workers_.emplace_back([this] { Work(); });
  }
  ~JobSystem() override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    for (std::thread& t : workers_) t.join();
  }
  int thread_count() const override { return static_cast<int>(workers_.size()) + 1; }

  void ParallelFor(std::size_t count, std::size_t grain,
                   exo::core::FunctionRef<void(std::size_t, std::size_t)> fn) override {
    if (count == 0) return;
    if (grain == 0) grain = std::max<std::size_t>(1, count / (4 * static_cast<std::size_t>(thread_count())));
    Group group;
    group.fn = &fn;
    group.count = count;
    group.grain = grain;
    group.chunks = (count + grain - 1) / grain;
    std::unique_lock<std::mutex> lock(mutex_);
    group.sequence = next_sequence_++;
    group.next_open = open_;
    open_ = &group;
    wake_.notify_all();
    // Help until every chunk of this group has run: our own chunks first, then those of groups
    // opened since (work nested in chunks that are running).
    while (group.done < group.chunks) {
      if (!RunOneChunk(lock, &group) && !RunOneChunk(lock, nullptr, group.sequence + 1) && group.done < group.chunks)
        wake_.wait(lock);
    }
    if (group.error) std::rethrow_exception(group.error);
  }

 private:
  struct Group {
    exo::core::FunctionRef<void(std::size_t, std::size_t)>* fn = nullptr;
    std::size_t count = 0, grain = 1, chunks = 0;
    std::size_t claimed = 0, done = 0;
    std::uint64_t sequence = 0;  // groups are numbered as they open
    bool failed = false;
    std::exception_ptr error;
    Group* next_open = nullptr;
  };

  // Claims and runs one chunk of `only`, or of the newest open group with chunks left numbered at
  // least `first`; false when there is none. Called and returns with the lock held.
  bool RunOneChunk(std::unique_lock<std::mutex>& lock, Group* only, std::uint64_t first = 0) {
    Group* g = only;
    if (!g)
      for (g = open_; g && (g->claimed == g->chunks || g->sequence < first); g = g->next_open) {
      }
    if (!g || g->claimed == g->chunks) return false;
    const std::size_t c = g->claimed++;
    if (g->claimed == g->chunks) Unlink(g);  // fully claimed: nobody else looks at it
    const bool skip = g->failed;
    lock.unlock();
    std::exception_ptr error;
    if (!skip) {
      const std::size_t b = c * g->grain;
      try {
        (*g->fn)(b, std::min(g->count, b + g->grain));
      } catch (...) {
        error = std::current_exception();
      }
    }
    lock.lock();
    if (error && !g->failed) {
      g->failed = true;
      g->error = error;
    }
    // The group's owner may return as soon as done reaches chunks and we release the lock.
    if (++g->done == g->chunks) wake_.notify_all();
    return true;
  }

  void Unlink(Group* g) {
    for (Group** p = &open_; *p; p = &(*p)->next_open)
      if (*p == g) {
        *p = g->next_open;
        return;
      }
  }

  void Work() {
    std::unique_lock<std::mutex> lock(mutex_);
    while (!stop_)
      if (!RunOneChunk(lock, nullptr)) wake_.wait(lock);
  }

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable wake_;
  Group* open_ = nullptr;  // newest first
  std::uint64_t next_sequence_ = 0;
  bool stop_ = false;
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) return std::fprintf(stderr, "usage: crowd CHAR.exo [INSTANCES [FRAMES [THREADS [TIMINGS.csv]]]]\n"), 2;
  const std::size_t instances = argc > 2 ? std::strtoul(argv[2], nullptr, 10) : 100;
  const std::size_t frames = argc > 3 ? std::strtoul(argv[3], nullptr, 10) : 120;
  const int threads = argc > 4 ? std::atoi(argv[4]) : 2;
  if (instances == 0 || frames == 0 || threads < 1) return std::fprintf(stderr, "crowd: instances, frames and threads must be >= 1\n"), 2;

  // The character, loaded and validated once; every instance reads it.
  std::ifstream file(argv[1], std::ios::binary);
  const std::vector<char> bytes{std::istreambuf_iterator<char>(file), std::istreambuf_iterator<char>()};
  exo::rig::RigAsset asset;
  std::string why;
  if (!exo::rig::ReadRigAsset(std::as_bytes(std::span(bytes)), &asset, &why))
    return std::fprintf(stderr, "%s: %s\n", argv[1], why.c_str()), 2;
  const exo::rig::Rig& rig = asset.rig;

  // Each instance: its buffers, its morph weights, its animation and time offset, its sampling
  // cursor (so playback searches keys from the last frame's). All sized here, once.
  struct Actor {
    exo::rig::RigInstance rig;
    std::vector<float> weights;
    const exo::rig::Animation* animation = nullptr;
    exo::rig::SamplingCursor cursor;
    float offset = 0.0f;
  };
  std::vector<Actor> crowd(instances);
  for (std::size_t i = 0; i < instances; ++i) {
    Actor& a = crowd[i];
    a.rig.Resize(rig);
    a.weights = asset.rest_weights;
    a.offset = 0.37f * static_cast<float>(i);
    if (asset.animations.empty()) continue;
    a.animation = &asset.animations[i % asset.animations.size()];
    a.cursor.Resize(*a.animation);
    const char* reason = "";
    if (!exo::rig::SamplingJob{a.animation, 0.0f, &a.cursor, a.rig.locals, a.weights}.Validate(&reason))
      return std::fprintf(stderr, "%s: animation %zu: %s\n", argv[1], i % asset.animations.size(), reason), 2;
  }

  JobSystem jobs(threads);
  constexpr double kDt = 1.0 / 60.0;
  std::vector<double> ms(frames);
  std::atomic<bool> ok{true};
  for (std::size_t f = 0; f < frames; ++f) {
    const auto start = std::chrono::steady_clock::now();
    const double now = static_cast<double>(f) * kDt;
    jobs.ParallelFor(instances, 1, [&](std::size_t b, std::size_t e) {
      for (std::size_t i = b; i < e; ++i) {
        Actor& a = crowd[i];
        a.rig.SetRest(rig);
        if (a.animation) {
          const float d = a.animation->duration;
          const float t = d > 0.0f ? static_cast<float>(std::fmod(now + a.offset, static_cast<double>(d))) : 0.0f;
          exo::rig::SamplingJob{a.animation, t, &a.cursor, a.rig.locals, a.weights}.Run();
        }
        if (!exo::rig::EvaluateRig(rig, a.rig, kDt, jobs)) ok = false;  // only an unsized instance fails
      }
    });
    ms[f] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  }
  if (!ok) return std::fprintf(stderr, "crowd: an instance could not be evaluated\n"), 1;

  std::uint64_t hash = 0xcbf29ce484222325ull;  // FNV-1a 64 over every instance's final positions
  for (const Actor& a : crowd)
    for (const exo::core::Vec3f& p : a.rig.positions())
      for (std::size_t i = 0; i < sizeof p; ++i) hash = (hash ^ reinterpret_cast<const unsigned char*>(p.data())[i]) * 0x100000001b3ull;

  if (argc > 5) {
    std::ofstream csv(argv[5]);
    csv << "frame,ms\n";
    for (std::size_t f = 0; f < frames; ++f) csv << f << ',' << ms[f] << '\n';
    if (!csv) return std::fprintf(stderr, "crowd: could not write %s\n", argv[5]), 2;
  }
  std::vector<double> sorted = ms;
  std::sort(sorted.begin(), sorted.end());
  std::printf("%zu instances x %zu vertices, %zu frames, %d threads\n", instances, rig.vertex_count, frames, threads);
  std::printf("ms per frame: min %.3f median %.3f max %.3f\n", sorted.front(), sorted[sorted.size() / 2], sorted.back());
  std::printf("checksum %016llx\n", static_cast<unsigned long long>(hash));
  return 0;
}
