// Recorder: raw DDS readers hand each sample's bytes to a queue (their buffer, swapped for a
// reused one, nothing else, so the DDS threads that also feed the services are never held up
// by compression or disk); one writer thread turns the queue into MCAP messages.
#include "ttvla/record/record.h"

#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>

#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

namespace ttvla::record {

namespace {

int64_t thread_cpu_ns() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return int64_t{t.tv_sec} * 1'000'000'000 + t.tv_nsec;
}

// Whether a thread of this process that went SCHED_IDLE may come back to SCHED_OTHER at `nice`
// (root, CAP_SYS_NICE, or an RLIMIT_NICE of at least 20 - nice), tried on a thread of its own:
// a thread that cannot come back stays SCHED_IDLE for good.
bool may_leave_sched_idle(int nice) {
  bool may = false;
  std::thread([&] {
    const sched_param param{};
    may = setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), nice) == 0 &&
          sched_setscheduler(0, SCHED_IDLE, &param) == 0 && sched_setscheduler(0, SCHED_OTHER, &param) == 0;
  }).join();
  return may;
}

int64_t realtime_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

struct Item {
  size_t topic_index = 0;
  std::vector<uint8_t> bytes;
  uint64_t log_time_ns = 0;
  uint64_t publish_time_ns = 0;
  uint32_t sequence = 0;
};

}  // namespace

struct Recorder::Impl {
  std::string path;
  RecorderOptions options;
  std::vector<dds::TopicSpec> specs;
  std::vector<uint16_t> channel_ids;  // per spec
  uint16_t image_channel = 0;
  uint16_t transforms_channel = 0;
  std::vector<uint8_t> transforms_scratch;  // the writer thread's FrameTransforms message
  mcap::Writer writer;

  mutable std::mutex mutex;
  std::condition_variable wake;
  std::condition_variable drained;
  std::deque<Item> queue;
  size_t queued_bytes = 0;
  // Buffers of written items, kept for the next samples: a camera frame is ~1 MB, and a fresh
  // allocation of that size costs page faults on every sample.
  std::vector<std::vector<uint8_t>> spare_buffers;
  static constexpr size_t kSpareBuffers = 16;
  std::vector<uint8_t> image_header;  // the writer thread's camera-view header
  bool stopping = false;
  uint64_t flush_requests = 0, flushes_done = 0;
  std::vector<TopicCounts> counts;  // per spec
  std::atomic<uint64_t> images_written{0};  // counted by the writer thread, read by counts()
  std::atomic<uint64_t> bytes_written{0};  // the writer's count, published by the writer thread
  std::atomic<int64_t> writer_cpu_ns{0};   // published by the writer thread
  std::atomic<uint64_t> writer_input_bytes{0};
  size_t queue_peak_bytes = 0;             // under `mutex`

  std::vector<std::unique_ptr<dds::RawReader>> readers;
  std::thread thread;
  bool stopped = false;
  bool writer_idle = false, idle_failure_logged = false;  // the writer thread's own

  Impl(const std::string& p, RecorderOptions o) : path(p), options(std::move(o)), writer(p, options.mcap) {}

  void enqueue(size_t topic_index, const dds::RawSample& sample) {
    Item item;
    item.topic_index = topic_index;
    item.log_time_ns = static_cast<uint64_t>(sample.reception_timestamp_ns > 0 ? sample.reception_timestamp_ns : realtime_ns());
    item.publish_time_ns = static_cast<uint64_t>(sample.source_timestamp_ns);
    item.sequence = static_cast<uint32_t>(sample.writer_sequence);
    std::lock_guard<std::mutex> lock(mutex);
    ++counts[topic_index].received;
    if (queued_bytes + sample.size > options.queue_limit_bytes) {
      if (counts[topic_index].dropped++ == 0)
        spdlog::warn("record: the writer is behind by {} MiB: dropping {} samples (counted)", queued_bytes >> 20,
                     specs[topic_index].topic);
      return;
    }
    // The smallest spare that holds this sample (the reader gets it for its next one, likely as
    // large), else the largest: camera frames keep frame-sized buffers, small topics small ones.
    auto better = [&](const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {
      const bool a_fits = a.capacity() >= sample.size, b_fits = b.capacity() >= sample.size;
      if (a_fits != b_fits) return a_fits;
      return a_fits ? a.capacity() < b.capacity() : a.capacity() > b.capacity();
    };
    const auto spare = std::min_element(spare_buffers.begin(), spare_buffers.end(), better);
    if (spare != spare_buffers.end()) {
      item.bytes = std::move(*spare);
      spare_buffers.erase(spare);
    }
    if (sample.buffer) {
      item.bytes.swap(*sample.buffer);  // the reader fills the spare next time: no copy of the frame
    } else {
      item.bytes.assign(sample.bytes, sample.bytes + sample.size);
    }
    queued_bytes += sample.size;
    queue_peak_bytes = std::max(queue_peak_bytes, queued_bytes);
    queue.push_back(std::move(item));
    wake.notify_one();
  }

  // SCHED_IDLE on (the writer is ahead) or off (SCHED_OTHER at its nice value) for this thread.
  void set_writer_idle(bool idle) {
    if (idle == writer_idle) return;
    const sched_param param{};
    if (sched_setscheduler(0, idle ? SCHED_IDLE : SCHED_OTHER, &param) == 0) {
      writer_idle = idle;
    } else if (!idle_failure_logged) {
      idle_failure_logged = true;
      spdlog::warn("record: cannot change the writer thread's scheduling policy: {}", std::strerror(errno));
    }
  }

  void write_loop() {
    // Compression and disk writes give way to the control loop: this thread runs at a lower
    // priority and uses what the services leave, its queue absorbing the bursts.
    if (options.writer_nice > getpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid))) && setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), options.writer_nice) != 0)
      spdlog::warn("record: cannot lower the writer thread's priority: {}", std::strerror(errno));
    std::unique_lock<std::mutex> lock(mutex);
    while (true) {
      wake.wait(lock, [&] { return stopping || !queue.empty() || flush_requests > flushes_done; });
      while (!queue.empty()) {
        Item item = std::move(queue.front());
        queue.pop_front();
        queued_bytes -= item.bytes.size();
        const bool ahead = !stopping && flush_requests == flushes_done && queued_bytes < options.catch_up_bytes;
        lock.unlock();
        // Idle only while the lock is free: a starved thread holding it would stall the DDS
        // threads that queue samples.
        if (options.idle_while_ahead) set_writer_idle(ahead);
        write_item(item);
        if (options.idle_while_ahead) set_writer_idle(false);
        bytes_written = writer.bytes_written();
        lock.lock();
        ++counts[item.topic_index].written;
        if (spare_buffers.size() < kSpareBuffers) spare_buffers.push_back(std::move(item.bytes));
      }
      // The writer's account, once per drained queue rather than per message (a system call).
      writer_cpu_ns = thread_cpu_ns();
      writer_input_bytes = writer.chunked_bytes();
      if (flush_requests > flushes_done) {
        const uint64_t target = flush_requests;
        lock.unlock();
        writer.flush();
        lock.lock();
        flushes_done = target;
        drained.notify_all();
      }
      if (stopping && queue.empty()) return;
    }
  }

  void write_item(const Item& item) {
    writer.write(channel_ids[item.topic_index], item.sequence, item.log_time_ns, item.publish_time_ns, item.bytes.data(),
                 item.bytes.size());
    if (image_channel != 0 && specs[item.topic_index].topic == dds::topic::kObservation) {
      // The frame's capture time is the observation's publish time (both CLOCK_REALTIME here).
      if (write_camera_view(writer, image_channel, item.sequence, item.log_time_ns, item.publish_time_ns,
                            item.bytes.data(), item.bytes.size(), image_header))
        ++images_written;
    }
    if (transforms_channel != 0 && specs[item.topic_index].topic == dds::topic::kSimState &&
        frame_transforms_from_sim_state(item.bytes.data(), item.bytes.size(), item.publish_time_ns, transforms_scratch))
      writer.write(transforms_channel, item.sequence, item.log_time_ns, item.publish_time_ns, transforms_scratch.data(),
                   transforms_scratch.size());
  }
};

Recorder::Recorder(dds::Participant& participant, const std::string& path, RecorderOptions options)
    : impl_(std::make_unique<Impl>(path, std::move(options))) {
  Impl& s = *impl_;
  if (s.options.idle_while_ahead && !may_leave_sched_idle(std::max(s.options.writer_nice, getpriority(PRIO_PROCESS, 0)))) {
    // Without a way back, a writer that fell behind could never catch up: it stays at its nice value.
    s.options.idle_while_ahead = false;
    spdlog::warn("record: this process may not leave SCHED_IDLE (no CAP_SYS_NICE, RLIMIT_NICE under {}): the writer "
                 "compresses at nice {} instead of on idle CPU only",
                 20 - s.options.writer_nice, s.options.writer_nice);
  }
  s.specs = select_topics(s.options.topics);
  s.counts.resize(s.specs.size());
  std::map<std::string, uint16_t> schema_ids;
  for (const auto& spec : s.specs) {
    auto [it, inserted] = schema_ids.emplace(spec.type_name, 0);
    if (inserted) it->second = s.writer.add_schema(spec.type_name, "omgidl", contract_idl());
    s.channel_ids.push_back(s.writer.add_channel(it->second, spec.topic, "cdr", channel_metadata(participant, spec)));
    if (s.options.images && spec.topic == dds::topic::kObservation) {
      const uint16_t image_schema = s.writer.add_schema(kImageSchemaName, "omgidl", foxglove_raw_image_idl());
      s.image_channel = s.writer.add_channel(image_schema, kImageTopic, "cdr",
                                             {{"source_topic", spec.topic}, {"encoding", "rgb8"}});
    }
    if (s.options.transforms && spec.topic == dds::topic::kSimState) {
      const uint16_t schema = s.writer.add_schema(kTransformsSchemaName, "omgidl", foxglove_frame_transforms_idl());
      s.transforms_channel = s.writer.add_channel(schema, kTransformsTopic, "cdr", {{"source_topic", spec.topic}});
    }
  }
  s.thread = std::thread([this] { impl_->write_loop(); });
  for (size_t i = 0; i < s.specs.size(); ++i)
    s.readers.push_back(std::make_unique<dds::RawReader>(
        participant, s.specs[i], [this, i](const dds::RawSample& sample) { impl_->enqueue(i, sample); }));
}

Recorder::~Recorder() {
  try {
    stop();
  } catch (const std::exception& e) {
    spdlog::error("record: closing {} failed: {}", impl_->path, e.what());
  }
}

void Recorder::stop() {
  Impl& s = *impl_;
  if (s.stopped) return;
  s.stopped = true;
  s.readers.clear();  // no callback runs after this
  {
    std::lock_guard<std::mutex> lock(s.mutex);
    s.stopping = true;
  }
  s.wake.notify_one();
  s.thread.join();
  s.writer.close();
  s.bytes_written = s.writer.bytes_written();
}

void Recorder::flush() {
  Impl& s = *impl_;
  std::unique_lock<std::mutex> lock(s.mutex);
  if (s.stopping) return;
  const uint64_t target = ++s.flush_requests;
  s.wake.notify_one();
  s.drained.wait(lock, [&] { return s.flushes_done >= target; });
}

bool Recorder::wait_for_writers(size_t count, std::chrono::milliseconds timeout) const {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (true) {
    bool all = true;
    for (const auto& reader : impl_->readers) all &= reader->matched() >= count;
    if (all) return true;
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

std::map<std::string, TopicCounts> Recorder::counts() const {
  // The readers' lost counts first, outside the mutex: Fast DDS calls enqueue() (which takes the
  // mutex) holding its reader's lock, and lost() takes that lock, so asking under the mutex is the
  // reverse order, a deadlock when a sample arrives meanwhile (found by ThreadSanitizer).
  std::vector<uint64_t> lost;
  for (const auto& reader : impl_->readers) lost.push_back(reader->lost());
  std::lock_guard<std::mutex> lock(impl_->mutex);
  std::map<std::string, TopicCounts> out;
  for (size_t i = 0; i < impl_->specs.size(); ++i) {
    out[impl_->specs[i].topic] = impl_->counts[i];
    if (i < lost.size()) out[impl_->specs[i].topic].lost = lost[i];
  }
  if (impl_->image_channel) out[kImageTopic].written = impl_->images_written;
  return out;
}

uint64_t Recorder::bytes_written() const { return impl_->bytes_written.load(); }

WriterStats Recorder::writer_stats() const {
  WriterStats stats{impl_->writer_cpu_ns.load() * 1e-9, impl_->writer_input_bytes.load(), 0};
  std::lock_guard<std::mutex> lock(impl_->mutex);
  stats.queue_peak_bytes = impl_->queue_peak_bytes;
  return stats;
}

const std::string& Recorder::path() const { return impl_->path; }

}  // namespace ttvla::record
