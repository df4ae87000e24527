// ReauthenticationWatch (common/dds/src/reauthentication.h): which dropped peer a secured
// participant gives up on, and when.
#include <gtest/gtest.h>

#include "../../../common/dds/src/reauthentication.h"

using namespace ttvla::dds;
using namespace std::chrono_literals;

namespace {

GuidPrefix peer(uint8_t id) {
  GuidPrefix p{};
  p[0] = id;
  return p;
}

const ReauthenticationWatch::Clock::time_point t0{};

}  // namespace

TEST(ReauthenticationWatch, ADroppedPeerBackButNotAuthorizedIsStuckOnceTheTimeoutPassed) {
  ReauthenticationWatch watch(30s);
  watch.dropped(peer(1));
  EXPECT_TRUE(watch.watching());
  EXPECT_FALSE(watch.stuck(t0 + 100s)) << "not back yet: nothing to give up on";
  watch.discovered(peer(1), t0);
  EXPECT_FALSE(watch.stuck(t0 + 29s));
  ASSERT_TRUE(watch.stuck(t0 + 30s));
  EXPECT_EQ(*watch.stuck(t0 + 30s), peer(1));
}

TEST(ReauthenticationWatch, AnAuthorizationOrAnOrderlyLeaveEndsTheWatch) {
  ReauthenticationWatch watch(30s);
  watch.dropped(peer(1));
  watch.dropped(peer(2));
  watch.discovered(peer(1), t0);
  watch.discovered(peer(2), t0);
  watch.authorized(peer(1));
  watch.removed(peer(2));
  EXPECT_FALSE(watch.stuck(t0 + 60s));
  EXPECT_FALSE(watch.watching());
}

TEST(ReauthenticationWatch, PeersNeverDroppedAreNotWatched) {
  ReauthenticationWatch watch(30s);
  watch.discovered(peer(3), t0);  // a peer met for the first time
  EXPECT_FALSE(watch.watching());
  EXPECT_FALSE(watch.stuck(t0 + 60s));
}

TEST(ReauthenticationWatch, TheTimeoutCountsFromTheFirstReturnNotFromLaterAnnouncements) {
  ReauthenticationWatch watch(30s);
  watch.dropped(peer(1));
  watch.discovered(peer(1), t0);
  watch.discovered(peer(1), t0 + 20s);
  EXPECT_TRUE(watch.stuck(t0 + 30s));
}

TEST(ReauthenticationWatch, APeerDroppedAgainWaitsForItsNextReturn) {
  ReauthenticationWatch watch(30s);
  watch.dropped(peer(1));
  watch.discovered(peer(1), t0);
  watch.dropped(peer(1));  // its lease ended here again before it authenticated
  EXPECT_FALSE(watch.stuck(t0 + 60s));
  watch.discovered(peer(1), t0 + 60s);
  EXPECT_FALSE(watch.stuck(t0 + 89s));
  EXPECT_TRUE(watch.stuck(t0 + 90s));
}
