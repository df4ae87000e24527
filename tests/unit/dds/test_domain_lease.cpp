// DomainLease: leased domains are exclusive while held (also within one process), consecutive
// when several are asked for, free again once the lease goes, and a bad range is refused.
#include <gtest/gtest.h>

#include <set>

#include "ttvla/dds/domain_lease.h"
#include "ttvla/dds/participant.h"

using ttvla::dds::DdsError;
using ttvla::dds::DomainLease;

// Each test its own range, one no other test leases from (see tests/support/domain.h): ctest
// runs these tests as processes of their own, at once.

TEST(DomainLease, HeldDomainsAreNeverLeasedTwice) {
  constexpr uint32_t kFirst = 221, kLast = 224;
  std::vector<DomainLease> leases;
  std::set<uint32_t> domains;
  for (uint32_t i = 0; i < kLast - kFirst + 1; ++i) {
    leases.push_back(DomainLease::acquire(kFirst, kLast));
    EXPECT_TRUE(domains.insert(leases.back().first()).second) << "domain " << leases.back().first() << " leased twice";
    EXPECT_GE(leases.back().first(), kFirst);
    EXPECT_LE(leases.back().first(), kLast);
  }
  EXPECT_THROW(DomainLease::acquire(kFirst, kLast), DdsError);  // all four held
  const uint32_t freed = leases.front().first();
  leases.erase(leases.begin());
  EXPECT_EQ(DomainLease::acquire(kFirst, kLast).first(), freed);
}

TEST(DomainLease, SeveralDomainsAreConsecutiveAndMoveWithTheLease) {
  constexpr uint32_t kFirst = 225, kLast = 228;
  DomainLease taken = DomainLease::acquire(kFirst + 1, kFirst + 1);  // leaves 225 and 227..228
  const DomainLease pair = DomainLease::acquire(kFirst, kLast, 2);
  EXPECT_EQ(pair.first(), kFirst + 2);
  EXPECT_EQ(pair.count(), 2u);
  DomainLease moved = std::move(taken);
  EXPECT_EQ(taken.count(), 0u);
  EXPECT_THROW(DomainLease::acquire(kFirst + 1, kFirst + 1), DdsError);  // still held, by `moved`
  moved = DomainLease();
  EXPECT_NO_THROW(DomainLease::acquire(kFirst + 1, kFirst + 1));
}

TEST(DomainLease, RangesOutsideTheDomainIdsAreRefused) {
  EXPECT_THROW(DomainLease::acquire(230, 240), DdsError);  // above 232
  EXPECT_THROW(DomainLease::acquire(10, 5), DdsError);
  EXPECT_THROW(DomainLease::acquire(10, 11, 3), DdsError);
  EXPECT_THROW(DomainLease::acquire(10, 11, 0), DdsError);
}
