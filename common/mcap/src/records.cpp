// MCAP record encoding and bounds-checked decoding, positioned file reads, chunk decompression.
#include "records.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <isa-l/crc.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>

namespace ttvla::mcap::detail {

std::string opcode_name(uint8_t opcode) {
  static const char* const kNames[] = {nullptr,         "Header",     "Footer",          "Schema",
                                       "Channel",       "Message",    "Chunk",           "Message Index",
                                       "Chunk Index",   "Attachment", "Attachment Index", "Statistics",
                                       "Metadata",      "Metadata Index", "Summary Offset", "Data End"};
  char code[8];
  std::snprintf(code, sizeof(code), "0x%02x", opcode);
  const char* name = opcode < sizeof(kNames) / sizeof(kNames[0]) ? kNames[opcode] : nullptr;
  return std::string(name ? name : "unknown") + " (" + code + ")";
}

std::string hex_bytes(const uint8_t* data, size_t n) {
  std::string out;
  char byte[4];
  for (size_t i = 0; i < n; ++i) {
    std::snprintf(byte, sizeof(byte), i ? " %02x" : "%02x", data[i]);
    out += byte;
  }
  return out;
}

std::string hex32(uint32_t v) {
  char s[12];
  std::snprintf(s, sizeof(s), "0x%08x", v);
  return s;
}

uint32_t crc32_update(uint32_t crc, const uint8_t* data, size_t n) {
  // ISA-L's gzip CRC is zlib's crc32 (same polynomial, reflection and pre/post inversion), folded
  // with carry-less multiplies: ~9x zlib's speed here, and every recorded byte passes through it.
  // It takes u64 lengths and a non-const pointer it does not write through.
  return crc32_gzip_refl(crc, const_cast<uint8_t*>(data), n);
}

// ---- Encoding -------------------------------------------------------------------------------

void encode_header(Encoder& e, const std::string& profile, const std::string& library) {
  const size_t at = e.begin_record(kHeader);
  e.string(profile);
  e.string(library);
  e.end_record(at);
}

void encode_schema(Encoder& e, const Schema& schema) {
  const size_t at = e.begin_record(kSchema);
  e.u16(schema.id);
  e.string(schema.name);
  e.string(schema.encoding);
  e.string(schema.data);  // bytes with a u32 length: the same layout as a string
  e.end_record(at);
}

void encode_channel(Encoder& e, const Channel& channel) {
  const size_t at = e.begin_record(kChannel);
  e.u16(channel.id);
  e.u16(channel.schema_id);
  e.string(channel.topic);
  e.string(channel.message_encoding);
  const size_t map_at = e.begin_u32_length();
  for (const auto& [key, value] : channel.metadata) {  // std::map: sorted, so deterministic
    e.string(key);
    e.string(value);
  }
  e.end_u32_length(map_at);
  e.end_record(at);
}

void encode_statistics(Encoder& e, const Statistics& s) {
  const size_t at = e.begin_record(kStatistics);
  e.u64(s.message_count);
  e.u16(s.schema_count);
  e.u32(s.channel_count);
  e.u32(s.attachment_count);
  e.u32(s.metadata_count);
  e.u32(s.chunk_count);
  e.u64(s.message_start_time_ns);
  e.u64(s.message_end_time_ns);
  const size_t map_at = e.begin_u32_length();
  for (const auto& [channel, count] : s.channel_message_counts) {
    e.u16(channel);
    e.u64(count);
  }
  e.end_u32_length(map_at);
  e.end_record(at);
}

void encode_chunk_index(Encoder& e, const ChunkIndex& c) {
  const size_t at = e.begin_record(kChunkIndex);
  e.u64(c.message_start_time_ns);
  e.u64(c.message_end_time_ns);
  e.u64(c.chunk_start_offset);
  e.u64(c.chunk_length);
  const size_t map_at = e.begin_u32_length();
  for (const auto& [channel, offset] : c.message_index_offsets) {
    e.u16(channel);
    e.u64(offset);
  }
  e.end_u32_length(map_at);
  e.u64(c.message_index_length);
  e.string(c.compression);
  e.u64(c.compressed_size);
  e.u64(c.uncompressed_size);
  e.end_record(at);
}

// ---- Decoding -------------------------------------------------------------------------------

std::string RecordPlace::describe() const {
  std::string s = opcode_name(opcode) + " record at offset " + std::to_string(offset);
  if (chunk_offset != UINT64_MAX) s += " of the records of the chunk at offset " + std::to_string(chunk_offset);
  return s;
}

void Decoder::fail(const std::string& what) const { throw FormatError(*place_.path, place_.describe() + ": " + what); }

const uint8_t* Decoder::bytes(uint64_t n, const char* field) {
  if (n > remaining())
    fail(std::string(field) + " at content byte " + std::to_string(base_ + pos_) + " needs " + std::to_string(n) +
         " bytes, only " + std::to_string(remaining()) + " left in the record");
  const uint8_t* p = data_ + pos_;
  pos_ += n;
  return p;
}

std::string Decoder::string(const char* field) {
  const uint32_t n = u32();
  const uint8_t* p = bytes(n, field);
  return std::string(reinterpret_cast<const char*>(p), n);
}

Decoder Decoder::u32_prefixed(const char* field) {
  const uint32_t n = u32();
  const size_t start = pos_;
  const uint8_t* p = bytes(n, field);
  Decoder sub(p, n, place_);
  sub.base_ = base_ + start;
  return sub;
}

void decode_header(Decoder& d, std::string& profile, std::string& library) {
  profile = d.string("profile");
  library = d.string("library");
}

Footer decode_footer(Decoder& d) {
  Footer f;
  f.summary_start = d.u64();
  f.summary_offset_start = d.u64();
  f.summary_crc = d.u32();
  return f;
}

Schema decode_schema(Decoder& d) {
  Schema s;
  s.id = d.u16();
  s.name = d.string("name");
  s.encoding = d.string("encoding");
  s.data = d.string("data");
  if (s.id == 0) d.fail("schema id 0 is reserved");
  return s;
}

Channel decode_channel(Decoder& d) {
  Channel c;
  c.id = d.u16();
  c.schema_id = d.u16();
  c.topic = d.string("topic");
  c.message_encoding = d.string("message_encoding");
  Decoder map = d.u32_prefixed("metadata");
  while (!map.done()) {
    std::string key = map.string("metadata key");
    c.metadata[key] = map.string("metadata value");
  }
  return c;
}

MessageRecord decode_message(Decoder& d) {
  MessageRecord m;
  m.channel_id = d.u16();
  m.sequence = d.u32();
  m.log_time_ns = d.u64();
  m.publish_time_ns = d.u64();
  m.size = d.remaining();
  m.data = d.bytes(m.size, "data");
  return m;
}

ChunkRecord decode_chunk(Decoder& d) {
  ChunkRecord c;
  c.message_start_time_ns = d.u64();
  c.message_end_time_ns = d.u64();
  c.uncompressed_size = d.u64();
  c.uncompressed_crc = d.u32();
  c.compression = d.string("compression");
  c.records_size = d.u64();
  c.records = d.bytes(c.records_size, "records");
  return c;
}

MessageIndexRecord decode_message_index(Decoder& d) {
  MessageIndexRecord m;
  m.channel_id = d.u16();
  Decoder array = d.u32_prefixed("records");
  m.entries.reserve(array.remaining() / 16);
  while (!array.done()) {
    const uint64_t log_time = array.u64();
    m.entries.emplace_back(log_time, array.u64());
  }
  return m;
}

ChunkIndex decode_chunk_index(Decoder& d) {
  ChunkIndex c;
  c.message_start_time_ns = d.u64();
  c.message_end_time_ns = d.u64();
  c.chunk_start_offset = d.u64();
  c.chunk_length = d.u64();
  Decoder map = d.u32_prefixed("message_index_offsets");
  while (!map.done()) {
    const uint16_t channel = map.u16();
    c.message_index_offsets[channel] = map.u64();
  }
  c.message_index_length = d.u64();
  c.compression = d.string("compression");
  c.compressed_size = d.u64();
  c.uncompressed_size = d.u64();
  return c;
}

Statistics decode_statistics(Decoder& d) {
  Statistics s;
  s.message_count = d.u64();
  s.schema_count = d.u16();
  s.channel_count = d.u32();
  s.attachment_count = d.u32();
  s.metadata_count = d.u32();
  s.chunk_count = d.u32();
  s.message_start_time_ns = d.u64();
  s.message_end_time_ns = d.u64();
  Decoder map = d.u32_prefixed("channel_message_counts");
  while (!map.done()) {
    const uint16_t channel = map.u16();
    s.channel_message_counts[channel] = map.u64();
  }
  return s;
}

SummaryOffset decode_summary_offset(Decoder& d) {
  SummaryOffset s;
  s.group_opcode = d.u8();
  s.group_start = d.u64();
  s.group_length = d.u64();
  return s;
}

void ChunkRecords::fail(const std::string& what) const {
  throw FormatError(path_, "record at offset " + std::to_string(pos_) + " of the records of the chunk at offset " +
                               std::to_string(chunk_offset_) + ": " + what);
}

bool ChunkRecords::next(InnerRecord& out) {
  if (pos_ == size_) return false;
  if (size_ - pos_ < kRecordPrefixBytes)
    fail("its 9-byte prefix runs past the chunk's " + std::to_string(size_) + " uncompressed bytes");
  uint64_t length;
  std::memcpy(&length, data_ + pos_ + 1, 8);
  if (length > size_ - pos_ - kRecordPrefixBytes)
    fail(opcode_name(data_[pos_]) + " content length " + std::to_string(length) + " runs past the chunk's " +
         std::to_string(size_) + " uncompressed bytes");
  out = {data_[pos_], pos_, data_ + pos_ + kRecordPrefixBytes, length};
  pos_ += kRecordPrefixBytes + length;
  return true;
}

// ---- The input file -------------------------------------------------------------------------

InputFile::InputFile(const std::string& path) : path_(path) {
  fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw McapError("mcap " + path + ": cannot open: " + std::strerror(errno));
  struct stat st;
  if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) {
    const std::string why = S_ISREG(st.st_mode) ? std::strerror(errno) : "not a regular file";
    ::close(fd_);
    throw McapError("mcap " + path + ": cannot read: " + why);
  }
  size_ = static_cast<uint64_t>(st.st_size);
}

InputFile::~InputFile() {
  if (fd_ >= 0) ::close(fd_);
}

void InputFile::read_at(uint64_t offset, void* dst, size_t n) const {
  auto* p = static_cast<uint8_t*>(dst);
  size_t done = 0;
  while (done < n) {
    const ssize_t r = ::pread(fd_, p + done, n - done, static_cast<off_t>(offset + done));
    if (r < 0 && errno == EINTR) continue;
    if (r < 0)
      throw McapError("mcap " + path_ + ": read of " + std::to_string(n) + " bytes at offset " + std::to_string(offset) +
                      " failed: " + std::strerror(errno));
    if (r == 0)
      throw McapError("mcap " + path_ + ": unexpected end of file reading " + std::to_string(n) + " bytes at offset " +
                      std::to_string(offset) + " (the file shrank to " + std::to_string(offset + done) + " bytes?)");
    done += static_cast<size_t>(r);
  }
}

uint32_t InputFile::crc_of_range(uint64_t begin, uint64_t end) const {
  assert(begin <= end && end <= size_);
  std::vector<uint8_t> block(std::min<uint64_t>(end - begin, 1 << 20));
  uint32_t crc = 0;
  for (uint64_t at = begin; at < end;) {
    const size_t n = static_cast<size_t>(std::min<uint64_t>(block.size(), end - at));
    read_at(at, block.data(), n);
    crc = crc32_update(crc, block.data(), n);
    at += n;
  }
  return crc;
}

bool read_record_head(const InputFile& file, uint64_t offset, uint64_t limit, RecordHead& head, std::string& why) {
  assert(offset <= limit && limit <= file.size());
  if (limit - offset < kRecordPrefixBytes) {
    why = "truncated record at offset " + std::to_string(offset) + " (its 9-byte prefix needs 9 bytes, " +
          std::to_string(limit - offset) + " left)";
    return false;
  }
  uint8_t prefix[kRecordPrefixBytes];
  file.read_at(offset, prefix, sizeof(prefix));
  head.opcode = prefix[0];
  head.offset = offset;
  std::memcpy(&head.content_length, prefix + 1, 8);
  if (head.content_length > limit - offset - kRecordPrefixBytes) {
    why = "truncated record at offset " + std::to_string(offset) + " (" + opcode_name(head.opcode) +
          ", content length " + std::to_string(head.content_length) + ", only " +
          std::to_string(limit - offset - kRecordPrefixBytes) + " bytes left)";
    return false;
  }
  return true;
}

uint64_t read_magic_and_header(const InputFile& file, std::string& profile, std::string& library) {
  const std::string& path = file.path();
  const uint64_t size = file.size();
  if (size == 0) throw McapError("mcap " + path + ": empty file (0 bytes), not an MCAP file");
  uint8_t start[kMagicBytes];
  const size_t n = static_cast<size_t>(std::min<uint64_t>(size, kMagicBytes));
  file.read_at(0, start, n);
  if (std::memcmp(start, kMagic, n) != 0)
    throw McapError("mcap " + path + ": not an MCAP file: it starts with " + hex_bytes(start, n) +
                    ", not the MCAP magic " + hex_bytes(kMagic, kMagicBytes));
  if (size < kMagicBytes + kRecordPrefixBytes)
    throw McapError("mcap " + path + ": truncated: " + std::to_string(size) +
                    " bytes, too short for the magic and a Header record");
  RecordHead head;
  std::string why;
  const bool complete = read_record_head(file, kMagicBytes, size, head, why);
  if (head.opcode != kHeader)
    throw McapError("mcap " + path + ": not an MCAP file: the record at offset 8 is " + opcode_name(head.opcode) +
                    ", not a Header (0x01)");
  if (!complete) throw McapError("mcap " + path + ": truncated inside the Header: " + why);
  std::vector<uint8_t> content;
  file.read_at(head.content_offset(), content, static_cast<size_t>(head.content_length));
  Decoder d(content.data(), content.size(), {&path, kHeader, kMagicBytes});
  decode_header(d, profile, library);
  return head.end();
}

void decompress_chunk(const std::string& path, uint64_t chunk_offset, const ChunkRecord& chunk, ZSTD_DCtx* dctx,
                      std::vector<uint8_t>& out) {
  const std::string where = "chunk at offset " + std::to_string(chunk_offset);
  if (chunk.uncompressed_size > kMaxChunkUncompressedBytes)
    throw FormatError(path, where + ": implausible uncompressed_size " + std::to_string(chunk.uncompressed_size));
  if (chunk.compression.empty()) {
    if (chunk.records_size != chunk.uncompressed_size)
      throw FormatError(path, where + ": uncompressed_size " + std::to_string(chunk.uncompressed_size) +
                                  " differs from its " + std::to_string(chunk.records_size) +
                                  " bytes of uncompressed records");
    out.assign(chunk.records, chunk.records + chunk.records_size);
  } else if (chunk.compression == "zstd") {
    assert(dctx != nullptr);
    // The frame's own content size, where it states it, catches a corrupt uncompressed_size before
    // it becomes an allocation (only when the records are one frame, as our writer makes them).
    const unsigned long long frame_size = ZSTD_getFrameContentSize(chunk.records, chunk.records_size);
    if (frame_size == ZSTD_CONTENTSIZE_ERROR)
      throw FormatError(path, where + ": zstd: its records do not start with a zstd frame header");
    const size_t first_frame_bytes = ZSTD_findFrameCompressedSize(chunk.records, chunk.records_size);
    if (frame_size != ZSTD_CONTENTSIZE_UNKNOWN && !ZSTD_isError(first_frame_bytes) &&
        first_frame_bytes == chunk.records_size && frame_size != chunk.uncompressed_size)
      throw FormatError(path, where + ": its zstd frame holds " + std::to_string(frame_size) +
                                  " bytes, uncompressed_size says " + std::to_string(chunk.uncompressed_size));
    // Frames without a content size: their blocks bound what they can produce (found by fuzzing:
    // an 812-byte file whose chunk claimed 2 GB; tests/fuzz/regressions/mcap).
    const unsigned long long bound = ZSTD_decompressBound(chunk.records, chunk.records_size);
    if (bound == ZSTD_CONTENTSIZE_ERROR)
      throw FormatError(path, where + ": zstd: its records are not whole zstd frames");
    if (chunk.uncompressed_size > bound)
      throw FormatError(path, where + ": uncompressed_size " + std::to_string(chunk.uncompressed_size) +
                                  " is more than its zstd frames can hold (" + std::to_string(bound) + ")");
    out.resize(chunk.uncompressed_size);
    const size_t n = ZSTD_decompressDCtx(dctx, out.data(), out.size(), chunk.records, chunk.records_size);
    if (ZSTD_isError(n)) throw FormatError(path, where + ": zstd: " + ZSTD_getErrorName(n));
    if (n != chunk.uncompressed_size)
      throw FormatError(path, where + ": zstd: decompressed to " + std::to_string(n) + " bytes, uncompressed_size says " +
                                  std::to_string(chunk.uncompressed_size));
  } else {
    throw FormatError(path, where + ": unsupported compression \"" + chunk.compression + "\" (this reader knows zstd and none)");
  }
  if (chunk.uncompressed_crc != 0) {
    const uint32_t computed = crc32_of(out.data(), out.size());
    if (computed != chunk.uncompressed_crc)
      throw FormatError(path, "chunk CRC mismatch at offset " + std::to_string(chunk_offset) + " (stored " +
                                  hex32(chunk.uncompressed_crc) + ", the " + std::to_string(out.size()) +
                                  " uncompressed bytes compute " + hex32(computed) + ")");
  }
}

}  // namespace ttvla::mcap::detail
