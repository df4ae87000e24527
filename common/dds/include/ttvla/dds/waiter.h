// A wake-up for a thread that serves several endpoints: the endpoints attached to a Waiter
// notify it from their DDS listeners when a sample arrives or a match changes, and the thread
// blocks in wait() instead of polling each endpoint with short timeouts. Notifications are
// counted, so none is lost between a look at the endpoints and the wait that follows it:
//
//   dds::Waiter waiter;
//   reader.attach(waiter);  writer.attach(waiter);
//   while (!stopping) {
//     const uint64_t seen = waiter.count();
//     while (reader.try_take(sample)) handle(sample);   // everything that is there now
//     waiter.wait(seen, std::chrono::seconds(1));       // returns at once if anything came since
//   }
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>

namespace ttvla::dds {

class Waiter {
 public:
  Waiter() = default;
  Waiter(const Waiter&) = delete;
  Waiter& operator=(const Waiter&) = delete;

  // Called by listeners (any thread) and by stop(): counts one event and wakes every waiter.
  void notify() {
    {
      std::lock_guard lock(mutex_);
      ++count_;
    }
    changed_.notify_all();
  }

  // Events so far; pass it to wait() after looking at the endpoints.
  uint64_t count() const {
    std::lock_guard lock(mutex_);
    return count_;
  }

  // Blocks until an event after `seen` or `timeout`; returns whether one came.
  bool wait(uint64_t seen, std::chrono::milliseconds timeout) const {
    std::unique_lock lock(mutex_);
    return changed_.wait_for(lock, timeout, [&] { return count_ != seen; });
  }

  // Blocks until `done()` holds (checked after each event) or `timeout` passes; returns done().
  template <typename Predicate>
  bool wait_until(Predicate done, std::chrono::milliseconds timeout) const {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (true) {
      const uint64_t seen = count();
      if (done()) return true;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) return done();
      wait(seen, left);
    }
  }

 private:
  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  uint64_t count_ = 0;
};

}  // namespace ttvla::dds
