// DomainLease: one flock per leased domain (see domain_lease.h).
#include "ttvla/dds/domain_lease.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>
#include <utility>

#include "ttvla/dds/participant.h"

namespace ttvla::dds {

namespace {

constexpr uint32_t kHighestDomain = 232;  // 7400 + 250 * 232 + participant offsets < 65536

// An open descriptor holding an exclusive lock on domain `id`'s lock file, or -1 if another
// process (or another lease of this one) holds it.
int lock_domain(uint32_t id) {
  const std::string path =
      (std::filesystem::temp_directory_path() / ("ttvla-dds-domain-" + std::to_string(id) + ".lock")).string();
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0666);
  if (fd < 0) return -1;
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

}  // namespace

DomainLease DomainLease::acquire(uint32_t first_domain, uint32_t last_domain, uint32_t count) {
  if (count == 0 || last_domain > kHighestDomain || first_domain > last_domain || last_domain - first_domain + 1 < count)
    throw DdsError("cannot lease " + std::to_string(count) + " consecutive DDS domains within " +
                   std::to_string(first_domain) + ".." + std::to_string(last_domain) + " (domains go up to " +
                   std::to_string(kHighestDomain) + ")");
  const uint32_t starts = last_domain - first_domain + 2 - count;  // candidate first domains
  const uint32_t offset = static_cast<uint32_t>(::getpid()) % starts;
  for (uint32_t i = 0; i < starts; ++i) {
    DomainLease lease;
    lease.first_ = first_domain + (offset + i) % starts;
    for (uint32_t k = 0; k < count; ++k) {
      const int fd = lock_domain(lease.first_ + k);
      if (fd < 0) break;
      lease.lock_fds_.push_back(fd);
    }
    if (lease.count() == count) return lease;
  }
  throw DdsError("every DDS domain within " + std::to_string(first_domain) + ".." + std::to_string(last_domain) +
                 " is leased by another process on this host (lock files ttvla-dds-domain-<id>.lock in " +
                 std::filesystem::temp_directory_path().string() + "); pass a domain explicitly");
}

DomainLease::DomainLease(DomainLease&& other) noexcept
    : first_(other.first_), lock_fds_(std::exchange(other.lock_fds_, {})) {}

DomainLease& DomainLease::operator=(DomainLease&& other) noexcept {
  if (this != &other) {
    release();
    first_ = other.first_;
    lock_fds_ = std::exchange(other.lock_fds_, {});
  }
  return *this;
}

DomainLease::~DomainLease() { release(); }

void DomainLease::release() {
  for (const int fd : lock_fds_) ::close(fd);
  lock_fds_.clear();
}

uint32_t domain_from_env_or_lease(DomainLease& lease, uint32_t count) {
  if (const char* env = std::getenv("TTVLA_DOMAIN"); env && *env) return domain_id_from_env(0);
  lease = DomainLease::acquire(100, 199, count);
  return lease.first();
}

}  // namespace ttvla::dds
