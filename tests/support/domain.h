// The DDS domain of a test process: leased, so that the test processes ctest runs at once never
// share one (two of them in one domain share participant ids and SHM ports).
#pragma once

#include <cstdint>
#include <cstdlib>

#include "ttvla/dds/domain_lease.h"

namespace ttvla::testing {

// This test process's domain, leased for its lifetime (the first call leases it, later calls
// return the same), within [TTVLA_DOMAIN_BASE + 1, 101]: domains above 101 put their RTPS ports
// (7400 + 250 x domain + ...) in Linux's ephemeral range, where any process's outgoing socket may
// hold one. 221..228 are the lease tests' own.
inline int test_domain() {
  static const ttvla::dds::DomainLease lease = [] {
    const char* base = std::getenv("TTVLA_DOMAIN_BASE");
    return ttvla::dds::DomainLease::acquire(static_cast<uint32_t>((base ? std::atoi(base) : 40) + 1), 101);
  }();
  return static_cast<int>(lease.first());
}

}  // namespace ttvla::testing
