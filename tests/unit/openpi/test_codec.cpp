// The openpi wire format: requests byte for byte as openpi's msgpack_numpy writes them, replies
// decoded or refused with a reason.
#include <gtest/gtest.h>

#include <cstring>
#include <string>

#include "ttvla/openpi/codec.h"

using namespace ttvla::openpi;

namespace {

std::vector<uint8_t> bytes(std::initializer_list<int> v) { return std::vector<uint8_t>(v.begin(), v.end()); }
void append(std::vector<uint8_t>& out, const std::string& s) { out.insert(out.end(), s.begin(), s.end()); }
void append(std::vector<uint8_t>& out, std::initializer_list<int> v) { out.insert(out.end(), v.begin(), v.end()); }

// A reply {"actions": <array>} with the array's parts given, built byte by byte.
std::vector<uint8_t> reply_with(const std::string& dtype, std::initializer_list<int> shape, const std::vector<uint8_t>& data,
                                bool bin_keys = true) {
  std::vector<uint8_t> out = bytes({0x81, 0xa7});
  append(out, "actions");
  auto key = [&](const std::string& k) {
    append(out, {bin_keys ? 0xc4 : 0xd9, static_cast<int>(k.size())});
    append(out, k);
  };
  append(out, {0x84});
  key("__ndarray__");
  append(out, {0xc3});
  key("data");
  append(out, {0xc4, static_cast<int>(data.size())});
  out.insert(out.end(), data.begin(), data.end());
  key("dtype");
  append(out, {0xa0 | static_cast<int>(dtype.size())});
  append(out, dtype);
  key("shape");
  append(out, {0x90 | static_cast<int>(shape.size())});
  append(out, shape);
  return out;
}

std::vector<uint8_t> float32s(std::initializer_list<float> v) {
  std::vector<uint8_t> out(v.size() * 4);
  std::memcpy(out.data(), std::data(v), out.size());
  return out;
}

}  // namespace

TEST(OpenpiCodec, AnArrayIsEncodedAsMsgpackNumpyWithBinKeys) {
  const uint8_t pixels[6] = {1, 2, 3, 4, 5, 6};
  Request r;
  r.add("img", uint8_array(pixels, {1, 2, 3}));
  r.add("prompt", std::string("go"));
  std::vector<uint8_t> out;
  encode(r, out);
  std::vector<uint8_t> want = bytes({0x82, 0xa3});
  append(want, "img");
  append(want, {0x84, 0xc4, 11});
  append(want, "__ndarray__");
  append(want, {0xc3, 0xc4, 4});
  append(want, "data");
  append(want, {0xc4, 6, 1, 2, 3, 4, 5, 6, 0xc4, 5});
  append(want, "dtype");
  append(want, {0xa3});
  append(want, "|u1");
  append(want, {0xc4, 5});
  append(want, "shape");
  append(want, {0x93, 1, 2, 3, 0xa6});
  append(want, "prompt");
  append(want, {0xa2});
  append(want, "go");
  EXPECT_EQ(out, want);
}

TEST(OpenpiCodec, AFloat64VectorIsEncodedWithItsLittleEndianBytes) {
  Request r;
  r.add("s", float64_array({1.0, -2.5}));
  std::vector<uint8_t> out;
  encode(r, out);
  std::vector<uint8_t> want = bytes({0x81, 0xa1, 's', 0x84, 0xc4, 11});
  append(want, "__ndarray__");
  append(want, {0xc3, 0xc4, 4});
  append(want, "data");
  append(want, {0xc4, 16});
  const double values[2] = {1.0, -2.5};
  want.insert(want.end(), reinterpret_cast<const uint8_t*>(values), reinterpret_cast<const uint8_t*>(values) + 16);
  append(want, {0xc4, 5});
  append(want, "dtype");
  append(want, {0xa3});
  append(want, "<f8");
  append(want, {0xc4, 5});
  append(want, "shape");
  append(want, {0x91, 2});
  EXPECT_EQ(out, want);
}

TEST(OpenpiCodec, AReplyOfFloat32ActionsDecodesAsRows) {
  const auto reply = reply_with("<f4", {2, 7}, float32s({0, 1, 2, 3, 4, 5, 6, 10, 11, 12, 13, 14, 15, 16}));
  const Reply r = decode_reply(reply.data(), reply.size());
  EXPECT_EQ(r.rows, 2);
  EXPECT_EQ(r.dims, 7);
  EXPECT_EQ(r.actions[7], 10.0);
  EXPECT_FALSE(r.adapter_version.has_value());
}

TEST(OpenpiCodec, AOneDimensionalActionIsOneRow) {
  const auto reply = reply_with("<f4", {7}, float32s({0, 1, 2, 3, 4, 5, 6}));
  const Reply r = decode_reply(reply.data(), reply.size());
  EXPECT_EQ(r.rows, 1);
  EXPECT_EQ(r.dims, 7);
}

TEST(OpenpiCodec, MalformedRepliesAreRefusedWithWhatWasWrong) {
  auto refusal = [](const std::vector<uint8_t>& b) {
    try {
      decode_reply(b.data(), b.size());
    } catch (const ProtocolError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(refusal(bytes({0xc1, 'x'})).find("not msgpack"), std::string::npos);
  EXPECT_NE(refusal(bytes({0x90})).find("not a map"), std::string::npos);
  EXPECT_NE(refusal(bytes({0x80})).find("no 'actions'"), std::string::npos);
  EXPECT_NE(refusal(reply_with("<i4", {1, 7}, std::vector<uint8_t>(28))).find("dtype '<i4'"), std::string::npos);
  EXPECT_NE(refusal(reply_with("<f4", {2, 7}, std::vector<uint8_t>(28))).find("needs 56"), std::string::npos);
  EXPECT_NE(refusal(reply_with("<f4", {1, 1, 7}, std::vector<uint8_t>(28))).find("rank 3"), std::string::npos);
  // str keys are not msgpack_numpy's array (openpi's decoder would not recognise it either)
  EXPECT_NE(refusal(reply_with("<f4", {1, 7}, std::vector<uint8_t>(28), false)).find("not a numpy array"),
            std::string::npos);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  EXPECT_NE(refusal(reply_with("<f4", {1, 7}, float32s({0, 0, nan, 0, 0, 0, 0}))).find("element 2 is not finite"),
            std::string::npos);
}

TEST(OpenpiCodec, TheMetadataFrameMustBeAMap) {
  EXPECT_EQ(decode_metadata(bytes({0x80}).data(), 1), "{}");
  EXPECT_THROW(decode_metadata(bytes({0xc0}).data(), 1), ProtocolError);
}

TEST(OpenpiCodec, AContainerClaimingMoreEntriesThanTheFrameHasBytesIsRefusedWithoutAllocating) {
  // An array header claiming 2^32 - 1 elements: msgpack-cxx would reserve ~64 GiB for it.
  const auto huge = bytes({0xdd, 0xff, 0xff, 0xff, 0xff});
  EXPECT_THROW(decode_reply(huge.data(), huge.size()), ProtocolError);
  EXPECT_THROW(decode_metadata(huge.data(), huge.size()), ProtocolError);
  std::vector<uint8_t> deep(64, 0x91);  // 64 nested one-element arrays
  deep.push_back(0xc0);
  EXPECT_THROW(decode_metadata(deep.data(), deep.size()), ProtocolError);
}
