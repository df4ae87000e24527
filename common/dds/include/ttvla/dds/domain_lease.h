// Domains of a process's own on this host. Two runs that pick a DDS domain by chance (a pid
// modulo a range) meet in one domain now and then: their participants then share participant
// ids and shared-memory ports, and a port reused by a newcomer can leave an older peer writing
// into a segment nobody reads. A lease is an exclusive flock on one lock file per domain
// (<temp>/ttvla-dds-domain-<id>.lock), held until the lease is destroyed or the process ends;
// every process that leases from the same temp folder sees the others' domains as taken.
//
//   dds::DomainLease lease = dds::DomainLease::acquire(100, 199, 2);   // two consecutive domains
//   setenv("TTVLA_DOMAIN", std::to_string(lease.first()).c_str(), 1);
#pragma once

#include <cstdint>
#include <vector>

namespace ttvla::dds {

class DomainLease {
 public:
  // `count` consecutive domains within [first_domain, last_domain] (last <= 232, the highest
  // domain whose RTPS ports fit in 16 bits) that no other lease holds; the search starts at a
  // place derived from the pid so that concurrent processes rarely contend. Throws DdsError when
  // the range is invalid or every candidate is held.
  static DomainLease acquire(uint32_t first_domain, uint32_t last_domain, uint32_t count = 1);

  DomainLease() = default;
  DomainLease(DomainLease&& other) noexcept;
  DomainLease& operator=(DomainLease&& other) noexcept;
  DomainLease(const DomainLease&) = delete;
  DomainLease& operator=(const DomainLease&) = delete;
  ~DomainLease();

  uint32_t first() const { return first_; }
  uint32_t count() const { return static_cast<uint32_t>(lock_fds_.size()); }

 private:
  void release();
  uint32_t first_ = 0;
  std::vector<int> lock_fds_;  // one open, flocked lock file per domain; closing releases it
};

// The domain of a run that starts its own services: $TTVLA_DOMAIN when set (checked as
// domain_id_from_env does), else the first of `count` consecutive domains leased from 100..199
// into `lease`, which the caller keeps for as long as the run lasts.
uint32_t domain_from_env_or_lease(DomainLease& lease, uint32_t count = 1);

}  // namespace ttvla::dds
