// FNV-1a 64: the published test vectors, continuation over split input, and the text form.
#include <gtest/gtest.h>

#include <string>

#include "ttvla/common/hash.h"

using namespace ttvla;

TEST(Fnv1a64, MatchesThePublishedTestVectors) {
  EXPECT_EQ(fnv1a64("", 0), 0xcbf29ce484222325ULL);
  EXPECT_EQ(fnv1a64("a", 1), 0xaf63dc4c8601ec8cULL);
  EXPECT_EQ(fnv1a64("foobar", 6), 0x85944171f73967e8ULL);
}

TEST(Fnv1a64, ContinuingOverPiecesEqualsHashingTheWhole) {
  const std::string whole = "pick up the red block";
  const uint64_t first = fnv1a64(whole.data(), 7);
  EXPECT_EQ(fnv1a64(whole.data() + 7, whole.size() - 7, first), fnv1a64(whole.data(), whole.size()));
}

TEST(Fnv1a64, TextIsThePrefixAndSixteenLowerCaseHexDigits) {
  EXPECT_EQ(fnv1a64_text(0x85944171f73967e8ULL), "fnv1a64:85944171f73967e8");
  EXPECT_EQ(fnv1a64_text(0x1ULL), "fnv1a64:0000000000000001");
}
