// mcap::Writer / Reader / recover: round trips, the on-disk layout against the spec, corruption,
// truncation and recovery, unknown records. Byte layouts in the hand-made files are written here
// from the spec, not with the library's encoder, so the two check each other.
#include <gtest/gtest.h>
#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "../../support/scratch.h"
#include "ttvla/mcap/mcap.h"

using namespace ttvla::mcap;

namespace {

const uint8_t kMagic[8] = {0x89, 'M', 'C', 'A', 'P', '0', '\r', '\n'};

struct Message {
  uint16_t channel_id;
  uint32_t sequence;
  uint64_t log_time_ns;
  uint64_t publish_time_ns;
  std::vector<uint8_t> data;
  bool operator==(const Message& o) const {
    return channel_id == o.channel_id && sequence == o.sequence && log_time_ns == o.log_time_ns &&
           publish_time_ns == o.publish_time_ns && data == o.data;
  }
};

std::vector<uint8_t> read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void write_bytes(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << path;
}

template <typename T>
T load(const std::vector<uint8_t>& bytes, size_t offset) {
  T v;
  std::memcpy(&v, bytes.data() + offset, sizeof(T));
  return v;
}

// zlib's crc32: a CRC-32 independent of the writer's (ISA-L).
uint32_t crc_of(const std::vector<uint8_t>& bytes, size_t begin, size_t end) {
  return static_cast<uint32_t>(::crc32(0, bytes.data() + begin, static_cast<uInt>(end - begin)));
}

// Message i of a sample recording: three channels, payloads of varied sizes, log times mostly
// increasing but every fifth one early (so start/end must be min/max, not first/last).
Message sample_message(uint32_t i) {
  Message m;
  m.channel_id = static_cast<uint16_t>(1 + i % 3);
  m.sequence = i / 3;
  m.log_time_ns = 1'000'000'000ull + i * 1'000'000ull - (i % 5 == 0 ? 1'500'000ull : 0);
  m.publish_time_ns = m.log_time_ns - 1000 - i;
  m.data.resize(10 + (i * 37) % 120);
  for (size_t j = 0; j < m.data.size(); ++j) m.data[j] = static_cast<uint8_t>(i * 31 + j * 7);
  return m;
}

// Writes the sample recording: two schemas, three channels, `count` messages; flush() after every
// `flush_every` messages (0: never). Returns the messages written.
std::vector<Message> write_sample(const std::string& path, const WriterOptions& options, uint32_t count,
                                  uint32_t flush_every = 0) {
  Writer w(path, options);
  const uint16_t image = w.add_schema("sensor_msgs::msg::Image", "omgidl", "struct Image { octet data[10]; };");
  const uint16_t joints = w.add_schema("ttvla::JointState", "omgidl", "struct JointState { double q[7]; };");
  EXPECT_EQ(image, 1);
  EXPECT_EQ(joints, 2);
  EXPECT_EQ(w.add_channel(image, "/camera/rgb", "cdr", {{"qos", "best_effort"}, {"rate_hz", "30"}}), 1);
  EXPECT_EQ(w.add_channel(joints, "/robot/joints", "cdr"), 2);
  EXPECT_EQ(w.add_channel(0, "/log", "json"), 3);
  std::vector<Message> written;
  for (uint32_t i = 0; i < count; ++i) {
    Message m = sample_message(i);
    w.write(m.channel_id, m.sequence, m.log_time_ns, m.publish_time_ns, m.data.data(), m.data.size());
    written.push_back(std::move(m));
    if (flush_every && (i + 1) % flush_every == 0) w.flush();
  }
  w.close();
  return written;
}

std::vector<Message> read_all(Reader& r) {
  std::vector<Message> out;
  MessageView v;
  while (r.next(v)) out.push_back({v.channel_id, v.sequence, v.log_time_ns, v.publish_time_ns,
                                   std::vector<uint8_t>(v.data, v.data + v.size)});
  return out;
}

// Runs `f`, expects McapError whose message holds every one of `parts`.
template <typename F>
void expect_mcap_error(F&& f, std::initializer_list<std::string> parts) {
  try {
    f();
    ADD_FAILURE() << "no McapError thrown";
  } catch (const McapError& e) {
    for (const std::string& part : parts)
      EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << "\"" << part << "\" not in: " << e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected McapError, got: " << e.what();
  }
}

// A little-endian record builder straight from the spec.
struct Bytes {
  std::vector<uint8_t> b;
  template <typename T>
  Bytes& put(T v) {
    const auto* p = reinterpret_cast<const uint8_t*>(&v);
    b.insert(b.end(), p, p + sizeof(T));
    return *this;
  }
  Bytes& str(const std::string& s) {
    put<uint32_t>(static_cast<uint32_t>(s.size()));
    b.insert(b.end(), s.begin(), s.end());
    return *this;
  }
  Bytes& raw(const std::vector<uint8_t>& v) {
    b.insert(b.end(), v.begin(), v.end());
    return *this;
  }
  Bytes& record(uint8_t opcode, const Bytes& content) {
    put<uint8_t>(opcode).put<uint64_t>(content.b.size());
    return raw(content.b);
  }
};

// A test's scratch files (names carry the pid: see support/scratch.h), removed when it ends.
class ScratchFiles {
 public:
  ~ScratchFiles() {
    std::error_code ec;
    for (const std::string& path : paths_) std::filesystem::remove(path, ec);
  }
  std::string scratch(const std::string& name) {
    paths_.push_back(ttvla::test::scratch_path(name));
    return paths_.back();
  }

 private:
  std::vector<std::string> paths_;
};

class Mcap : public ::testing::Test, protected ScratchFiles {};
class McapRoundTrip : public ::testing::TestWithParam<bool>, protected ScratchFiles {};

}  // namespace

TEST_P(McapRoundTrip, MessagesAcrossManyChunksReadBackIdenticalWithMatchingStatistics) {
  const std::string path = scratch(GetParam() ? "roundtrip_zstd.mcap" : "roundtrip_raw.mcap");
  WriterOptions options;
  options.profile = "ttvla";
  options.chunk_size_bytes = 2000;
  options.compress = GetParam();
  Statistics written_stats;
  std::vector<Message> written;
  {
    Writer w(path, options);
    w.add_schema("sensor_msgs::msg::Image", "omgidl", "struct Image { octet data[10]; };");
    w.add_schema("ttvla::JointState", "omgidl", "struct JointState { double q[7]; };");
    w.add_channel(1, "/camera/rgb", "cdr", {{"qos", "best_effort"}, {"rate_hz", "30"}});
    w.add_channel(2, "/robot/joints", "cdr");
    w.add_channel(0, "/log", "json");
    for (uint32_t i = 0; i < 300; ++i) {
      Message m = sample_message(i);
      w.write(m.channel_id, m.sequence, m.log_time_ns, m.publish_time_ns, m.data.data(), m.data.size());
      written.push_back(std::move(m));
    }
    w.close();
    written_stats = w.statistics();
    EXPECT_EQ(w.bytes_written(), std::filesystem::file_size(path));
    uint64_t chunked = 0;
    const Reader written_file(path);  // a named reader: a temporary would die before the loop ran
    for (const ChunkIndex& c : written_file.chunk_indexes()) chunked += c.uncompressed_size;
    EXPECT_EQ(w.chunked_bytes(), chunked);
  }

  Reader r(path);
  EXPECT_EQ(r.profile(), "ttvla");
  EXPECT_EQ(r.library(), "ttvla");
  ASSERT_EQ(r.schemas().size(), 2u);
  EXPECT_EQ(r.schemas().at(2).name, "ttvla::JointState");
  EXPECT_EQ(r.schemas().at(1).data, "struct Image { octet data[10]; };");
  ASSERT_EQ(r.channels().size(), 3u);
  EXPECT_EQ(r.channels().at(1).topic, "/camera/rgb");
  EXPECT_EQ(r.channels().at(1).metadata.at("rate_hz"), "30");
  EXPECT_EQ(r.channels().at(3).schema_id, 0);
  EXPECT_EQ(r.channels().at(3).message_encoding, "json");

  EXPECT_EQ(read_all(r), written);
  r.rewind();
  EXPECT_EQ(read_all(r), written) << "rewind() starts over";

  const Statistics& s = r.statistics();
  EXPECT_EQ(s, written_stats);
  EXPECT_EQ(s.message_count, 300u);
  EXPECT_EQ(s.schema_count, 2);
  EXPECT_EQ(s.channel_count, 3u);
  EXPECT_EQ(s.channel_message_counts, (std::map<uint16_t, uint64_t>{{1, 100}, {2, 100}, {3, 100}}));
  EXPECT_EQ(s.message_start_time_ns, sample_message(0).log_time_ns);  // the early one
  EXPECT_EQ(s.message_end_time_ns, sample_message(299).log_time_ns);
  EXPECT_GT(s.chunk_count, 5u);
  ASSERT_EQ(r.chunk_indexes().size(), s.chunk_count);
  for (const ChunkIndex& c : r.chunk_indexes()) {
    EXPECT_EQ(c.compression, GetParam() ? "zstd" : "");
    if (&c != &r.chunk_indexes().back()) {
      EXPECT_GE(c.uncompressed_size, 2000u) << "closed once full";
    }
    EXPECT_LT(c.uncompressed_size, 2000u + 200u);
    EXPECT_LE(c.message_start_time_ns, c.message_end_time_ns);
    EXPECT_EQ(c.message_index_offsets.size(), 3u);
  }
  r.verify();
}

INSTANTIATE_TEST_SUITE_P(Compression, McapRoundTrip, ::testing::Bool(),
                         [](const auto& info) { return info.param ? "Zstd" : "Uncompressed"; });

// zstd's fast (negative) levels, which `ttvla record --zstd-level` accepts, read back intact.
TEST_F(Mcap, FastZstdLevelsReadBackIntact) {
  WriterOptions options;
  options.chunk_size_bytes = 1500;
  for (int level : {-7, 1}) {
    options.zstd_level = level;
    const std::string path = scratch("level" + std::to_string(level) + ".mcap");
    const std::vector<Message> written = write_sample(path, options, 200);
    Reader r(path);
    EXPECT_EQ(read_all(r), written) << "level " << level;
  }
}

// Camera frames repeat most of the frame before them, about a megabyte back (the observation and
// then its camera view, per step). The golden recording's real frames, rewritten with the default
// options, compress to under 40% of what the level's own hash table (2^14 entries at level 1,
// which cannot keep positions that far back) gives (here ~31%), and read back intact.
TEST_F(Mcap, RecordedFramesReachTheFrameBeforeWithTheDefaultHashTable) {
  Reader golden(std::string(TTVLA_SOURCE_DIR) + "/tests/data/golden/loop.mcap");
  const std::vector<Message> messages = read_all(golden);
  ASSERT_GT(golden.statistics().message_count, 100u);
  auto rewrite = [&](const WriterOptions& options, const std::string& name) {
    const std::string path = scratch(name);
    {
      Writer w(path, options);
      for (const auto& [id, schema] : golden.schemas()) w.add_schema(schema);
      for (const auto& [id, channel] : golden.channels()) w.add_channel(channel);
      for (const Message& m : messages)
        w.write(m.channel_id, m.sequence, m.log_time_ns, m.publish_time_ns, m.data.data(), m.data.size());
    }
    Reader r(path);
    EXPECT_EQ(read_all(r), messages) << name;
    return std::filesystem::file_size(path);
  };
  WriterOptions options;
  options.chunk_size_bytes = 8 << 20;  // the recorder's
  const uintmax_t with_defaults = rewrite(options, "defaults.mcap");
  options.min_hash_log = 0;
  const uintmax_t with_the_levels_table = rewrite(options, "levels_table.mcap");
  EXPECT_LT(with_defaults * 5, with_the_levels_table * 2)
      << with_defaults << " bytes with the default table, " << with_the_levels_table << " with the level's";
}

TEST_F(Mcap, WritingTheSameCallsGivesByteIdenticalFiles) {
  WriterOptions options;
  options.chunk_size_bytes = 1500;
  const std::string a = scratch("deterministic_a.mcap"), b = scratch("deterministic_b.mcap");
  write_sample(a, options, 200, 17);
  write_sample(b, options, 200, 17);
  const std::vector<uint8_t> bytes_a = read_bytes(a);
  EXPECT_GT(bytes_a.size(), 1000u);
  EXPECT_EQ(bytes_a, read_bytes(b));
}

TEST_P(McapRoundTrip, AMessageWrittenInTwoPartsIsTheJoinedMessage) {
  // The recorder writes a camera view as its header plus pixels that stay in the observation.
  WriterOptions options;
  options.compress = GetParam();
  options.chunk_size_bytes = 3000;
  std::vector<uint8_t> payload(5000);
  for (size_t i = 0; i < payload.size(); ++i) payload[i] = static_cast<uint8_t>(i * 7 + i / 256);
  const std::string tag = GetParam() ? "_zstd.mcap" : "_raw.mcap";
  const std::string joined = scratch("joined" + tag), parts = scratch("parts" + tag);
  for (const std::string& path : {joined, parts}) {
    Writer writer(path, options);
    const uint16_t channel = writer.add_channel(0, "/camera", "cdr");
    for (uint32_t i = 0; i < 4; ++i) {
      const size_t split = 37 * i;  // 0: all in the tail
      if (path == joined)
        writer.write(channel, i, 10 + i, 10 + i, payload.data(), payload.size());
      else
        writer.write(channel, i, 10 + i, 10 + i, payload.data(), split, payload.data() + split, payload.size() - split);
    }
    writer.close();
  }
  EXPECT_EQ(read_bytes(joined), read_bytes(parts));
  Reader reader(parts);
  EXPECT_NO_THROW(reader.verify());
  MessageView m;
  ASSERT_TRUE(reader.next(m));
  EXPECT_EQ(std::vector<uint8_t>(m.data, m.data + m.size), payload);
}

TEST_F(Mcap, LayoutFollowsTheSpecMagicsDataEndFooterAndSummaryCrc) {
  const std::string path = scratch("layout.mcap");
  WriterOptions options;
  options.chunk_size_bytes = 1000;
  write_sample(path, options, 60);
  const std::vector<uint8_t> f = read_bytes(path);
  ASSERT_GT(f.size(), 16u + 9u + 20u);
  EXPECT_EQ(0, std::memcmp(f.data(), kMagic, 8));
  EXPECT_EQ(0, std::memcmp(f.data() + f.size() - 8, kMagic, 8));
  EXPECT_EQ(f[8], 0x01) << "Header first";

  // Footer: opcode, length 20, summary_start, summary_offset_start, summary_crc.
  const size_t footer = f.size() - 8 - 29;
  ASSERT_EQ(f[footer], 0x02);
  EXPECT_EQ(load<uint64_t>(f, footer + 1), 20u);
  const uint64_t summary_start = load<uint64_t>(f, footer + 9);
  const uint64_t summary_offset_start = load<uint64_t>(f, footer + 17);
  const uint32_t summary_crc = load<uint32_t>(f, footer + 25);
  ASSERT_GT(summary_start, 0u);
  ASSERT_LT(summary_start, summary_offset_start);
  ASSERT_LT(summary_offset_start, footer);
  EXPECT_EQ(summary_crc, crc_of(f, summary_start, footer + 25)) << "summary start through summary_offset_start";

  // Data End right before the summary, its CRC over everything before it.
  const size_t data_end = summary_start - 13;
  ASSERT_EQ(f[data_end], 0x0F);
  EXPECT_EQ(load<uint64_t>(f, data_end + 1), 4u);
  EXPECT_EQ(load<uint32_t>(f, data_end + 9), crc_of(f, 0, data_end));

  // The summary opens with the schemas; the summary offset section holds one record per group,
  // each pointing at a run of records of its opcode: schemas, channels, statistics, chunk indexes.
  EXPECT_EQ(f[summary_start], 0x03);
  std::vector<uint8_t> groups;
  for (size_t at = summary_offset_start; at < footer;) {
    ASSERT_EQ(f[at], 0x0E);
    ASSERT_EQ(load<uint64_t>(f, at + 1), 17u);
    const uint8_t group_opcode = f[at + 9];
    const uint64_t group_start = load<uint64_t>(f, at + 10), group_length = load<uint64_t>(f, at + 18);
    groups.push_back(group_opcode);
    for (uint64_t r = group_start; r < group_start + group_length; r += 9 + load<uint64_t>(f, r + 1))
      EXPECT_EQ(f[r], group_opcode) << "record at " << r;
    at += 9 + 17;
  }
  EXPECT_EQ(groups, (std::vector<uint8_t>{0x03, 0x04, 0x0B, 0x08}));

  // Chunk indexes point at Chunk records and their Message Index records.
  Reader r(path);
  ASSERT_GT(r.chunk_indexes().size(), 1u);
  for (const ChunkIndex& c : r.chunk_indexes()) {
    EXPECT_EQ(f[c.chunk_start_offset], 0x06);
    EXPECT_EQ(load<uint64_t>(f, c.chunk_start_offset + 1) + 9, c.chunk_length);
    uint64_t index_bytes = 0;
    for (const auto& [channel, offset] : c.message_index_offsets) {
      EXPECT_EQ(f[offset], 0x07);
      EXPECT_EQ(load<uint16_t>(f, offset + 9), channel);
      index_bytes += 9 + load<uint64_t>(f, offset + 1);
    }
    EXPECT_EQ(index_bytes, c.message_index_length);
    EXPECT_EQ(c.message_index_offsets.begin()->second, c.chunk_start_offset + c.chunk_length) << "right after its chunk";
  }
  r.verify();
}

TEST_F(Mcap, AFileWithoutMessagesIsValid) {
  const std::string path = scratch("empty_recording.mcap");
  { Writer w(path); }  // the destructor closes
  Reader r(path);
  MessageView v;
  EXPECT_FALSE(r.next(v));
  EXPECT_EQ(r.statistics().message_count, 0u);
  EXPECT_EQ(r.statistics().chunk_count, 0u);
  EXPECT_TRUE(r.chunk_indexes().empty());
  r.verify();
}

TEST_F(Mcap, WriterRejectsUnknownIdsAndUseAfterClose) {
  const std::string path = scratch("writer_errors.mcap");
  Writer w(path);
  EXPECT_THROW(w.add_channel(7, "/x", "cdr"), std::invalid_argument);
  const uint16_t schema = w.add_schema("S", "omgidl", "struct S {};");
  const uint16_t channel = w.add_channel(schema, "/x", "cdr");
  const uint8_t byte = 1;
  EXPECT_THROW(w.write(channel + 1, 0, 0, 0, &byte, 1), std::invalid_argument);
  // Explicit ids (as recover() copies them): the same record again is fine, other content is not.
  EXPECT_EQ(w.add_schema(Schema{9, "T", "omgidl", ""}), 9);
  EXPECT_EQ(w.add_schema(Schema{9, "T", "omgidl", ""}), 9);
  EXPECT_THROW(w.add_schema(Schema{9, "U", "omgidl", ""}), std::invalid_argument);
  EXPECT_THROW(w.add_schema(Schema{0, "U", "omgidl", ""}), std::invalid_argument);
  EXPECT_EQ(w.add_schema("next", "omgidl", ""), 10) << "auto ids continue after the largest";
  w.write(channel, 0, 5, 5, &byte, 1);
  w.close();
  w.close();  // idempotent
  EXPECT_THROW(w.write(channel, 1, 6, 6, &byte, 1), std::logic_error);
  Reader r(path);
  EXPECT_EQ(r.statistics().message_count, 1u);
  r.verify();
}

TEST_F(Mcap, WriterFailsLoudlyWhenThePathCannotBeCreated) {
  expect_mcap_error([] { Writer w("/nonexistent_dir_ttvla/x.mcap"); }, {"/nonexistent_dir_ttvla/x.mcap", "cannot create"});
}

TEST_F(Mcap, FlippedByteInCompressedChunkThrowsNamingTheChunkOffset) {
  const std::string path = scratch("flip_chunk.mcap");
  WriterOptions options;
  options.chunk_size_bytes = 1500;
  const std::vector<Message> written = write_sample(path, options, 120);
  uint64_t chunk_offset, flip_at;
  size_t messages_before = 0;
  {
    Reader r(path);
    ASSERT_GT(r.chunk_indexes().size(), 3u);
    const ChunkIndex& c = r.chunk_indexes()[1];
    chunk_offset = c.chunk_start_offset;
    // The records are the chunk record's last compressed_size bytes; flip one in their middle.
    flip_at = c.chunk_start_offset + c.chunk_length - c.compressed_size / 2;
  }
  std::vector<uint8_t> f = read_bytes(path);
  f[flip_at] ^= 0x5A;
  write_bytes(path, f);

  Reader r(path);  // the summary is intact: opening works
  MessageView v;
  const std::string at = "offset " + std::to_string(chunk_offset);
  expect_mcap_error([&] {
    while (r.next(v)) ++messages_before;
  }, {path, at});
  EXPECT_GT(messages_before, 0u) << "the first chunk read fine";
  // next() goes on after the bad chunk, to the end.
  size_t messages_after = 0;
  while (r.next(v)) ++messages_after;
  EXPECT_GT(messages_after, 0u);
  EXPECT_LT(messages_before + messages_after, written.size());
  expect_mcap_error([&] { r.verify(); }, {path, at});
}

TEST_F(Mcap, FlippedByteInUncompressedChunkIsAChunkCrcMismatch) {
  const std::string path = scratch("flip_raw_chunk.mcap");
  WriterOptions options;
  options.chunk_size_bytes = 1500;
  options.compress = false;
  write_sample(path, options, 120);
  uint64_t chunk_offset, flip_at;
  {
    Reader r(path);
    const ChunkIndex& c = r.chunk_indexes()[2];
    chunk_offset = c.chunk_start_offset;
    flip_at = c.chunk_start_offset + c.chunk_length - 3;  // the last message's payload
  }
  std::vector<uint8_t> f = read_bytes(path);
  f[flip_at] ^= 0x01;
  write_bytes(path, f);
  Reader r(path);
  MessageView v;
  expect_mcap_error([&] { while (r.next(v)) {} }, {"chunk CRC mismatch at offset " + std::to_string(chunk_offset)});
  expect_mcap_error([&] { r.verify(); }, {"chunk CRC mismatch at offset " + std::to_string(chunk_offset)});
}

TEST_F(Mcap, FlippedByteInTheSummaryFailsTheSummaryCrc) {
  const std::string path = scratch("flip_summary.mcap");
  write_sample(path, {}, 30);
  std::vector<uint8_t> f = read_bytes(path);
  const uint64_t summary_start = load<uint64_t>(f, f.size() - 8 - 29 + 9);
  // Inside the first summary Schema's name: parses fine, only the CRC can tell.
  f[summary_start + 9 + 2 + 4 + 3] ^= 0x20;
  write_bytes(path, f);
  expect_mcap_error([&] {
    Reader r(path);
    r.verify();
  }, {path, "summary CRC mismatch", "offset " + std::to_string(summary_start)});
}

TEST_F(Mcap, FlippedByteOutsideChunksFailsTheDataSectionCrc) {
  const std::string path = scratch("flip_data.mcap");
  write_sample(path, {}, 30);
  std::vector<uint8_t> f = read_bytes(path);
  // Header content at 17: profile "" (u32 length), library (u32 length at 21, "ttvla" at 25).
  f[25 + 1] ^= 0x01;
  write_bytes(path, f);
  Reader r(path);
  EXPECT_EQ(r.library(), "tuvla");
  expect_mcap_error([&] { r.verify(); }, {"data section CRC mismatch"});
}

TEST_F(Mcap, VerifyCatchesAMessageIndexThatPointsNowhere) {
  const std::string path = scratch("bad_message_index.mcap");
  WriterOptions options;
  options.chunk_size_bytes = 1500;
  write_sample(path, options, 60);
  uint64_t index_offset;
  {
    Reader r(path);
    index_offset = r.chunk_indexes()[0].message_index_offsets.at(2);
  }
  std::vector<uint8_t> f = read_bytes(path);
  // Record prefix 9, channel_id 2, array length 4, then (log_time u64, offset u64): shift the offset.
  f[index_offset + 9 + 2 + 4 + 8] += 1;
  write_bytes(path, f);
  Reader r(path);
  expect_mcap_error([&] { r.verify(); }, {"Message Index", "offset " + std::to_string(index_offset), "is not a message"});
}

TEST_F(Mcap, VerifyComparesStatisticsWithTheDataSection) {
  const std::string path = scratch("bad_statistics.mcap");
  write_sample(path, {}, 30);
  std::vector<uint8_t> f = read_bytes(path);
  const size_t footer = f.size() - 8 - 29;
  std::memset(f.data() + footer + 25, 0, 4);  // summary_crc 0 means "not computed": the edit is read
  // Find the Statistics record through the summary offsets and bump its message_count.
  const uint64_t summary_offset_start = load<uint64_t>(f, footer + 17);
  for (size_t at = summary_offset_start; at < footer; at += 26)
    if (f[at + 9] == 0x0B) f[load<uint64_t>(f, at + 10) + 9] += 1;
  write_bytes(path, f);
  Reader r(path);
  EXPECT_EQ(r.statistics().message_count, 31u);
  expect_mcap_error([&] { r.verify(); }, {"Statistics", "message_count 31", "holds 30"});
}

TEST_F(Mcap, EmptyAndNonMcapFilesGiveClearErrors) {
  const std::string empty = scratch("empty.bin"), text = scratch("text.bin"), other = scratch("other.bin");
  write_bytes(empty, {});
  write_bytes(text, std::vector<uint8_t>{'h', 'e', 'l', 'l', 'o', ' ', 'w', 'o', 'r', 'l', 'd', '\n'});
  // The magic, then something that is not a Header.
  Bytes b;
  b.b.assign(kMagic, kMagic + 8);
  b.record(0x05, Bytes().put<uint16_t>(1));
  write_bytes(other, b.b);
  expect_mcap_error([&] { Reader r(empty); }, {empty, "empty file"});
  expect_mcap_error([&] { Reader r(text); }, {text, "not an MCAP file", "68 65 6c 6c"});
  expect_mcap_error([&] { Reader r(other); }, {other, "not an MCAP file", "offset 8", "not a Header"});
  expect_mcap_error([&] { Reader r(scratch("does_not_exist.mcap")); }, {"does_not_exist.mcap", "cannot open"});
  expect_mcap_error([&] { recover(empty, scratch("recovered_empty.mcap")); }, {"empty file"});
  expect_mcap_error([&] { recover(text, scratch("recovered_text.mcap")); }, {"not an MCAP file"});
}

// A file as a killed recorder leaves it: cut at many offsets. The reader refuses each (without
// crashing or hanging); recover() turns each into a valid file holding exactly the complete chunks.
TEST_F(Mcap, TruncatedFilesAreRefusedAndRecoverKeepsExactlyTheCompleteChunks) {
  const std::string path = scratch("full.mcap"), cut_path = scratch("cut.mcap"),
                    out_path = scratch("recovered.mcap");
  WriterOptions options;
  options.chunk_size_bytes = 1 << 20;  // chunk boundaries come from flush() alone
  constexpr uint32_t kPerChunk = 7;
  const std::vector<Message> written = write_sample(path, options, 20 * kPerChunk + 3, kPerChunk);
  std::vector<ChunkIndex> chunks;
  uint64_t header_end;
  {
    Reader r(path);
    chunks = r.chunk_indexes();
    header_end = 8 + 9 + load<uint64_t>(read_bytes(path), 9);
  }
  ASSERT_EQ(chunks.size(), 21u);
  const std::vector<uint8_t> full = read_bytes(path);

  std::vector<uint64_t> cuts;
  for (uint64_t cut = 0; cut < full.size(); cut += 97) cuts.push_back(cut);
  for (const ChunkIndex& c : chunks)  // right at and one byte short of each chunk's end
    for (uint64_t cut : {c.chunk_start_offset + c.chunk_length - 1, c.chunk_start_offset + c.chunk_length})
      cuts.push_back(cut);
  cuts.push_back(full.size() - 1);

  for (const uint64_t cut : cuts) {
    SCOPED_TRACE("cut at " + std::to_string(cut) + " of " + std::to_string(full.size()));
    write_bytes(cut_path, std::vector<uint8_t>(full.begin(), full.begin() + static_cast<long>(cut)));
    EXPECT_THROW(Reader r(cut_path), McapError);
    if (cut < header_end) {
      EXPECT_THROW(recover(cut_path, out_path), McapError);
      continue;
    }
    const RecoverReport report = recover(cut_path, out_path);
    size_t complete_chunks = 0;
    for (const ChunkIndex& c : chunks) complete_chunks += c.chunk_start_offset + c.chunk_length <= cut;
    const size_t expected_messages = std::min<size_t>(complete_chunks * kPerChunk, written.size());
    EXPECT_EQ(report.chunks_recovered, complete_chunks);
    EXPECT_EQ(report.messages_recovered, expected_messages);
    EXPECT_FALSE(report.stop_reason.empty());
    EXPECT_LE(report.bytes_dropped, cut - header_end);

    Reader r(out_path);
    r.verify();
    EXPECT_EQ(r.statistics().message_count, expected_messages);
    EXPECT_EQ(r.statistics().chunk_count, complete_chunks);
    if (complete_chunks > 0) {
      EXPECT_EQ(r.channels().size(), 3u) << "all defined before the first chunk";
    }
    const std::vector<Message> got = read_all(r);
    EXPECT_TRUE(std::equal(got.begin(), got.end(), written.begin()) && got.size() == expected_messages);
  }
}

TEST_F(Mcap, TruncatedFileErrorSaysSoAndPointsAtRecover) {
  const std::string path = scratch("truncated_msg.mcap");
  write_sample(path, {}, 30, 10);
  std::vector<uint8_t> f = read_bytes(path);
  f.resize(f.size() * 2 / 3);
  write_bytes(path, f);
  expect_mcap_error([&] { Reader r(path); }, {path, "truncated", "recover()"});
  const RecoverReport report = recover(path, scratch("truncated_msg_out.mcap"));
  EXPECT_NE(report.stop_reason.find("truncated record at offset"), std::string::npos) << report.stop_reason;
  EXPECT_GT(report.bytes_dropped, 0u);
}

TEST_F(Mcap, RecoverOfACompleteFileKeepsEverything) {
  const std::string path = scratch("complete.mcap"), out = scratch("complete_recovered.mcap");
  WriterOptions options;
  options.profile = "ros2";
  const std::vector<Message> written = write_sample(path, options, 100, 9);
  const RecoverReport report = recover(path, out);
  EXPECT_EQ(report.stop_reason, "end of data section");
  EXPECT_EQ(report.bytes_dropped, 0u);
  EXPECT_EQ(report.messages_recovered, 100u);
  EXPECT_EQ(report.chunks_recovered, 12u);
  Reader r(out);
  r.verify();
  EXPECT_EQ(r.profile(), "ros2") << "the input's profile";
  EXPECT_EQ(r.statistics().chunk_count, 12u) << "one output chunk per input chunk";
  EXPECT_EQ(read_all(r), written);
  EXPECT_THROW(recover(path, path), std::invalid_argument);
}

TEST_F(Mcap, CorruptChunkStopsRecoveryThere) {
  const std::string path = scratch("corrupt_mid.mcap"), out = scratch("corrupt_mid_recovered.mcap");
  const std::vector<Message> written = write_sample(path, {}, 50, 10);
  uint64_t bad_chunk;
  {
    Reader r(path);
    const ChunkIndex& c = r.chunk_indexes()[3];
    bad_chunk = c.chunk_start_offset;
    std::vector<uint8_t> f = read_bytes(path);
    f[c.chunk_start_offset + c.chunk_length - c.compressed_size / 2] ^= 0xFF;
    write_bytes(path, f);
  }
  const RecoverReport report = recover(path, out);
  EXPECT_EQ(report.chunks_recovered, 3u);
  EXPECT_EQ(report.messages_recovered, 30u);
  EXPECT_NE(report.stop_reason.find("offset " + std::to_string(bad_chunk)), std::string::npos) << report.stop_reason;
  Reader r(out);
  r.verify();
  EXPECT_EQ(r.statistics().message_count, 30u);
}

TEST_F(Mcap, FlushedDataSurvivesAWriterThatNeverCloses) {
  const std::string path = scratch("unclosed.mcap"), snapshot = scratch("unclosed_snapshot.mcap");
  Writer w(path);
  const uint16_t channel = w.add_channel(0, "/log", "json");
  const std::string payload = "{\"step\": 1}";
  for (uint32_t i = 0; i < 25; ++i)
    w.write(channel, i, 100 + i, 100 + i, reinterpret_cast<const uint8_t*>(payload.data()), payload.size());
  w.flush();
  EXPECT_EQ(w.bytes_written(), std::filesystem::file_size(path)) << "nothing held back in user space";
  w.write(channel, 25, 200, 200, reinterpret_cast<const uint8_t*>(payload.data()), payload.size());  // not flushed
  write_bytes(snapshot, read_bytes(path));  // what a crash now would leave
  expect_mcap_error([&] { Reader r(snapshot); }, {"truncated", "recover()"});
  const RecoverReport report = recover(snapshot, scratch("unclosed_recovered.mcap"));
  EXPECT_EQ(report.messages_recovered, 25u);
  EXPECT_EQ(report.chunks_recovered, 1u);
  EXPECT_EQ(report.bytes_dropped, 0u);
}

// A hand-made file (no summary, as the spec allows) with records this library never writes:
// unknown opcodes in the data section and inside a chunk, known records with extra trailing bytes.
TEST_F(Mcap, UnknownRecordsAndExtraBytesAreSkipped) {
  const std::string path = scratch("unknown_records.mcap");
  Bytes channel;
  channel.put<uint16_t>(4).put<uint16_t>(0).str("/hand").str("json").put<uint32_t>(0);
  channel.put<uint8_t>(0xAB).put<uint8_t>(0xCD);  // extra bytes a future spec version might add
  auto message = [](uint32_t sequence, uint64_t time, const std::string& data) {
    Bytes m;
    m.put<uint16_t>(4).put<uint32_t>(sequence).put<uint64_t>(time).put<uint64_t>(time + 1);
    m.b.insert(m.b.end(), data.begin(), data.end());
    return m;
  };
  Bytes records;  // an uncompressed chunk: a message, an unknown record, a message
  records.record(0x05, message(1, 20, "two"));
  records.record(0x99, Bytes().str("ignore me"));
  records.record(0x05, message(2, 30, "three"));
  Bytes chunk;
  chunk.put<uint64_t>(20).put<uint64_t>(30).put<uint64_t>(records.b.size());
  chunk.put<uint32_t>(static_cast<uint32_t>(::crc32(0, records.b.data(), static_cast<uInt>(records.b.size()))));
  chunk.str("").put<uint64_t>(records.b.size()).raw(records.b);

  Bytes f;
  f.b.assign(kMagic, kMagic + 8);
  f.record(0x01, Bytes().str("").str("hand"));
  f.record(0x80, Bytes().put<uint64_t>(0x1234));  // unknown, before anything else
  f.record(0x04, channel);
  f.record(0x05, message(0, 10, "one"));  // a message outside any chunk
  f.record(0xFE, Bytes());                // unknown, empty
  f.record(0x06, chunk);
  const auto data_crc = static_cast<uint32_t>(::crc32(0, f.b.data(), static_cast<uInt>(f.b.size())));
  f.record(0x0F, Bytes().put<uint32_t>(data_crc));
  f.record(0x02, Bytes().put<uint64_t>(0).put<uint64_t>(0).put<uint32_t>(0));  // no summary
  f.b.insert(f.b.end(), kMagic, kMagic + 8);
  write_bytes(path, f.b);

  Reader r(path);
  EXPECT_EQ(r.library(), "hand");
  ASSERT_EQ(r.channels().count(4), 1u);
  EXPECT_EQ(r.channels().at(4).topic, "/hand");
  EXPECT_EQ(r.statistics().message_count, 3u) << "counted from the data section without a summary";
  EXPECT_EQ(r.statistics().chunk_count, 1u);
  const std::vector<Message> got = read_all(r);
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(std::string(got[0].data.begin(), got[0].data.end()), "one");
  EXPECT_EQ(std::string(got[2].data.begin(), got[2].data.end()), "three");
  EXPECT_EQ(got[2].publish_time_ns, 31u);
  r.verify();

  const RecoverReport report = recover(path, scratch("unknown_records_recovered.mcap"));
  EXPECT_EQ(report.messages_recovered, 3u);
  EXPECT_EQ(report.stop_reason, "end of data section");
  Reader recovered(scratch("unknown_records_recovered.mcap"));
  recovered.verify();
  EXPECT_EQ(read_all(recovered), got);
}

TEST_F(Mcap, UnknownRecordSplicedIntoAWrittenFileIsSkipped) {
  // Splice an unknown record between two chunks of a real file; the summary is then stale, so read
  // it through recover(), which scans the data section.
  const std::string path = scratch("spliced.mcap"), out = scratch("spliced_recovered.mcap");
  WriterOptions options;
  options.compress = false;
  const std::vector<Message> written = write_sample(path, options, 40, 10);
  uint64_t second_chunk;
  {
    Reader r(path);
    second_chunk = r.chunk_indexes()[1].chunk_start_offset;
  }
  std::vector<uint8_t> f = read_bytes(path);
  Bytes unknown;
  unknown.record(0x42, Bytes().str("from a newer writer"));
  f.insert(f.begin() + static_cast<long>(second_chunk), unknown.b.begin(), unknown.b.end());
  write_bytes(path, f);
  const RecoverReport report = recover(path, out);
  EXPECT_EQ(report.messages_recovered, 40u);
  EXPECT_EQ(report.chunks_recovered, 4u);
  Reader r(out);
  r.verify();
  EXPECT_EQ(read_all(r), written);
}

// Random single-byte corruption anywhere: every call either works or throws McapError, never
// crashes, hangs or throws anything else (a corrupt length must not become a huge allocation).
TEST_F(Mcap, RandomByteFlipsGiveMcapErrorOrValidResultsNeverACrash) {
  const std::string path = scratch("fuzz_source.mcap"), bad = scratch("fuzz.mcap"),
                    out = scratch("fuzz_recovered.mcap");
  WriterOptions options;
  options.chunk_size_bytes = 800;
  write_sample(path, options, 60);
  const std::vector<uint8_t> good = read_bytes(path);
  uint64_t state = 0x9E3779B97F4A7C15ull;  // xorshift64: the same flips every run
  auto next_random = [&] {
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return state;
  };
  int reader_errors = 0;
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<uint8_t> f = good;
    const size_t at = next_random() % f.size();
    f[at] ^= static_cast<uint8_t>(1 + next_random() % 255);
    SCOPED_TRACE("flip at " + std::to_string(at));
    write_bytes(bad, f);
    try {
      Reader r(bad);
      MessageView v;
      for (int i = 0; i < 1000 && r.next(v); ++i) {
      }
      r.verify();
    } catch (const McapError&) {
      ++reader_errors;
    }
    try {
      recover(bad, out);
      Reader recovered(out);
      recovered.verify();
    } catch (const McapError&) {
      EXPECT_LT(at, 8u + 9u + 4u + 4u + 5u) << "recover() only gives up on a bad magic or header";
    }
  }
  EXPECT_GT(reader_errors, 170) << "CRCs catch nearly every flip";
}
