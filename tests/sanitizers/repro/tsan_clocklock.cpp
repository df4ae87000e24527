// Minimal reproduction of the ThreadSanitizer noise that tests/sanitizers/tsan_clocklock.c
// removes: clang 14's TSan does not intercept pthread_mutex_clocklock, which a steady-clock
// try_lock_until of a std::timed_mutex calls (glibc 2.30+, libstdc++), so the lock is invisible
// to it and the unlock is reported.
//
//   clang++ -fsanitize=thread -O1 tsan_clocklock.cpp -o repro && ./repro
//     -> WARNING: ThreadSanitizer: unlock of an unlocked mutex (or by a wrong thread)
//   clang -O2 -fPIC -c ../tsan_clocklock.c -o shim.o
//   clang++ -fsanitize=thread -O1 tsan_clocklock.cpp shim.o -o repro && ./repro
//     -> no report
#include <chrono>
#include <mutex>

int main() {
  std::timed_mutex m;
  if (!m.try_lock_until(std::chrono::steady_clock::now() + std::chrono::seconds(1))) return 1;
  m.unlock();
  return 0;
}
