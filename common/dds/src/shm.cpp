// Removal of Fast DDS shared-memory leftovers of dead processes (see shm.h for the rules).
#include "ttvla/dds/shm.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <set>

namespace ttvla::dds {

namespace fs = std::filesystem;

namespace {

bool starts_with(const std::string& s, const std::string& prefix) { return s.compare(0, prefix.size(), prefix) == 0; }
bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// A port or its lock: "fastrtps_port7411", "fastrtps_port7411_el".
bool is_port_file(const std::string& name) { return starts_with(name, "fastrtps_port"); }

// True when some process holds a lock on `path` (flock locks of other open files conflict even
// inside this process, so our own live participants count as holders too).
bool is_locked(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return true;  // cannot tell: treat as in use
  const bool locked = ::flock(fd, LOCK_EX | LOCK_NB) != 0;
  if (!locked) ::flock(fd, LOCK_UN);
  ::close(fd);
  return locked;
}

bool is_young(const fs::path& path) {
  std::error_code ec;
  const auto written = fs::last_write_time(path, ec);
  if (ec) return true;
  return fs::file_time_type::clock::now() - written < std::chrono::seconds(2);
}

// The low 16 bits of the pid of every live process (Fast DDS keeps only those in a GUID prefix).
std::set<unsigned> live_pid_low_bits() {
  std::set<unsigned> pids;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator("/proc", ec)) {
    const std::string name = entry.path().filename().string();
    char* end = nullptr;
    const unsigned long pid = std::strtoul(name.c_str(), &end, 10);
    if (!name.empty() && *end == '\0') pids.insert(static_cast<unsigned>(pid & 0xffffu));
  }
  return pids;
}

// "fast_datasharing_01.0f.78.fd.6f.25.c0.f6.00.00.00.00_0.0.1.3": bytes 4 and 5 of the GUID
// prefix are the writer process's pid (little-endian low 16 bits). Returns false if unparsable.
bool datasharing_pid_bits(const std::string& name, unsigned& bits) {
  const std::string prefix = "fast_datasharing_";
  unsigned b[12];
  if (std::sscanf(name.c_str() + prefix.size(), "%2x.%2x.%2x.%2x.%2x.%2x.%2x.%2x.%2x.%2x.%2x.%2x", &b[0], &b[1], &b[2],
                  &b[3], &b[4], &b[5], &b[6], &b[7], &b[8], &b[9], &b[10], &b[11]) != 12)
    return false;
  if (b[0] != 0x01 || b[1] != 0x0f) return false;  // eProsima vendor id
  bits = b[4] | (b[5] << 8);
  return true;
}

void remove_file(const fs::path& path, ShmCleanResult& result) {
  std::error_code ec;
  if (fs::remove(path, ec)) result.removed_files.push_back(path.string());
}

}  // namespace

ShmCleanResult clean_shared_memory(const std::string& directory) {
  ShmCleanResult result;
  std::error_code ec;
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(directory, ec)) names.push_back(entry.path().filename().string());
  if (ec) return result;
  std::sort(names.begin(), names.end());

  std::set<unsigned> live;
  bool live_known = false;
  const fs::path dir(directory);
  for (const std::string& name : names) {
    if (is_port_file(name)) {
      continue;  // Fast DDS's to reset (see shm.h)
    } else if (starts_with(name, "fastrtps_") && ends_with(name, "_el")) {
      // A transport segment (fastrtps_<16 hex>) and its lock, held by its owner from creation to
      // exit. Segment names are random, so nobody opens a dead owner's segment again.
      const fs::path lock = dir / name;
      if (is_young(lock) || is_locked(lock)) {
        ++result.in_use;
        continue;
      }
      remove_file(dir / name.substr(0, name.size() - 3), result);
      remove_file(lock, result);
    } else if (starts_with(name, "fast_datasharing_")) {
      unsigned bits = 0;
      if (!datasharing_pid_bits(name, bits) || is_young(dir / name)) continue;
      if (!live_known) {
        live = live_pid_low_bits();
        live_known = true;
      }
      if (live.count(bits)) {
        ++result.in_use;
        continue;
      }
      remove_file(dir / name, result);
    }
  }
  if (!result.removed_files.empty())
    spdlog::info("dds: removed {} shared-memory leftovers of dead processes from {}", result.removed_files.size(),
                 directory);
  return result;
}

}  // namespace ttvla::dds
