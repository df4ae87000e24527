// MCAP records below the public API: opcodes, encoding into byte buffers, bounds-checked decoding,
// the input file, and chunk decompression. Shared by the writer, the reader and recover().
#pragma once

#include "ttvla/mcap/mcap.h"

#define ZSTD_STATIC_LINKING_ONLY  // ZSTD_decompressBound (exported by the shared library too)
#include <zstd.h>

#include <cassert>
#include <cstring>
#include <string>
#include <vector>

namespace ttvla::mcap::detail {

enum Opcode : uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kChunk = 0x06,
  kMessageIndex = 0x07,
  kChunkIndex = 0x08,
  kAttachment = 0x09,
  kAttachmentIndex = 0x0A,
  kStatistics = 0x0B,
  kMetadata = 0x0C,
  kMetadataIndex = 0x0D,
  kSummaryOffset = 0x0E,
  kDataEnd = 0x0F,
};

constexpr uint8_t kMagic[8] = {0x89, 'M', 'C', 'A', 'P', '0', '\r', '\n'};
constexpr uint64_t kMagicBytes = sizeof(kMagic);
constexpr uint64_t kRecordPrefixBytes = 1 + 8;        // opcode, content length
constexpr uint64_t kFooterContentBytes = 8 + 8 + 4;   // summary_start, summary_offset_start, crc
constexpr uint64_t kFooterRecordBytes = kRecordPrefixBytes + kFooterContentBytes;
constexpr uint64_t kMessageHeaderBytes = 2 + 4 + 8 + 8;  // channel, sequence, log and publish time
// A chunk may not claim more than this once decompressed: a corrupt size must not become a huge
// allocation. Far above any chunk a recorder makes (WriterOptions::chunk_size_bytes is MiBs).
constexpr uint64_t kMaxChunkUncompressedBytes = uint64_t(512) << 20;

std::string opcode_name(uint8_t opcode);  // "Chunk (0x06)", "unknown (0x42)"
std::string hex_bytes(const uint8_t* data, size_t n);  // "89 4d 43 ..."
std::string hex32(uint32_t v);  // "0x1234abcd"
uint32_t crc32_update(uint32_t crc, const uint8_t* data, size_t n);  // MCAP's CRC-32 (zlib's crc32)
inline uint32_t crc32_of(const uint8_t* data, size_t n) { return crc32_update(0, data, n); }

// A malformed record. detail() is the message without the "mcap <path>: " prefix, so recover()
// can report it as its stop reason.
class FormatError : public McapError {
 public:
  FormatError(const std::string& path, const std::string& detail)
      : McapError("mcap " + path + ": " + detail), detail_(detail) {}
  const std::string& detail() const { return detail_; }

 private:
  std::string detail_;
};

// ---- Encoding -------------------------------------------------------------------------------

class Encoder {
 public:
  explicit Encoder(std::vector<uint8_t>& out) : out_(out) {}
  void u8(uint8_t v) { out_.push_back(v); }
  void u16(uint16_t v) { put(&v, 2); }
  void u32(uint32_t v) { put(&v, 4); }
  void u64(uint64_t v) { put(&v, 8); }
  void raw(const void* data, size_t n) { put(data, n); }
  void string(const std::string& s) {
    u32(checked_u32(s.size()));
    raw(s.data(), s.size());
  }
  // Opens a record: writes the opcode and a placeholder length, returns where the length goes.
  size_t begin_record(uint8_t opcode) {
    u8(opcode);
    const size_t at = out_.size();
    u64(0);
    return at;
  }
  void end_record(size_t length_at) {
    const uint64_t length = out_.size() - length_at - 8;
    std::memcpy(out_.data() + length_at, &length, 8);
  }
  // Opens a u32-length-prefixed Map or Array; end_u32_length() fills in its byte length.
  size_t begin_u32_length() {
    const size_t at = out_.size();
    u32(0);
    return at;
  }
  void end_u32_length(size_t length_at) {
    const uint32_t length = checked_u32(out_.size() - length_at - 4);
    std::memcpy(out_.data() + length_at, &length, 4);
  }
  size_t size() const { return out_.size(); }

 private:
  static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "MCAP is little-endian; so is this host");
  void put(const void* data, size_t n) {
    const auto* p = static_cast<const uint8_t*>(data);
    out_.insert(out_.end(), p, p + n);
  }
  static uint32_t checked_u32(size_t n) {
    if (n > UINT32_MAX) throw std::length_error("mcap: field of " + std::to_string(n) + " bytes does not fit a u32 length");
    return static_cast<uint32_t>(n);
  }
  std::vector<uint8_t>& out_;
};

void encode_header(Encoder& e, const std::string& profile, const std::string& library);
void encode_schema(Encoder& e, const Schema& schema);
void encode_channel(Encoder& e, const Channel& channel);
void encode_statistics(Encoder& e, const Statistics& stats);
void encode_chunk_index(Encoder& e, const ChunkIndex& index);

// ---- Decoding -------------------------------------------------------------------------------

// Where a record lies, for error messages; cheap to make, the text is built only on failure.
struct RecordPlace {
  const std::string* path;
  uint8_t opcode;
  uint64_t offset;  // of the record's opcode: in the file, or in the chunk's records when in_chunk
  uint64_t chunk_offset = UINT64_MAX;  // file offset of the enclosing chunk; UINT64_MAX: none
  std::string describe() const;  // "Channel (0x04) record at offset 123 [in the chunk at offset 9]"
};

// A bounds-checked cursor over one record's content. Reads past the end throw FormatError naming
// the record and the field's byte offset.
class Decoder {
 public:
  Decoder(const uint8_t* data, size_t size, RecordPlace place) : data_(data), size_(size), place_(place) {}
  uint8_t u8() { return get<uint8_t>("u8"); }
  uint16_t u16() { return get<uint16_t>("u16"); }
  uint32_t u32() { return get<uint32_t>("u32"); }
  uint64_t u64() { return get<uint64_t>("u64"); }
  std::string string(const char* field);
  // The next `n` bytes, in place (valid as long as the record's buffer).
  const uint8_t* bytes(uint64_t n, const char* field);
  // A u32 byte length and a sub-decoder over exactly that many bytes (a Map or an Array).
  Decoder u32_prefixed(const char* field);
  size_t remaining() const { return size_ - pos_; }
  bool done() const { return pos_ == size_; }
  [[noreturn]] void fail(const std::string& what) const;

 private:
  template <typename T>
  T get(const char* type) {
    T v;
    std::memcpy(&v, bytes(sizeof(T), type), sizeof(T));
    return v;
  }
  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
  size_t base_ = 0;  // content byte of data_[0] (non-zero in a sub-decoder)
  RecordPlace place_;
};

struct Footer {
  uint64_t summary_start = 0;
  uint64_t summary_offset_start = 0;
  uint32_t summary_crc = 0;
};

struct ChunkRecord {
  uint64_t message_start_time_ns = 0;
  uint64_t message_end_time_ns = 0;
  uint64_t uncompressed_size = 0;
  uint32_t uncompressed_crc = 0;
  std::string compression;
  const uint8_t* records = nullptr;  // into the record's content buffer
  uint64_t records_size = 0;
};

struct MessageIndexRecord {
  uint16_t channel_id = 0;
  std::vector<std::pair<uint64_t, uint64_t>> entries;  // (log_time, offset in the chunk's records)
};

struct SummaryOffset {
  uint8_t group_opcode = 0;
  uint64_t group_start = 0;
  uint64_t group_length = 0;
};

// A Message record's fields, as the reader hands them out.
using MessageRecord = MessageView;

void decode_header(Decoder& d, std::string& profile, std::string& library);
Footer decode_footer(Decoder& d);
Schema decode_schema(Decoder& d);
Channel decode_channel(Decoder& d);
MessageRecord decode_message(Decoder& d);
ChunkRecord decode_chunk(Decoder& d);
MessageIndexRecord decode_message_index(Decoder& d);
ChunkIndex decode_chunk_index(Decoder& d);
Statistics decode_statistics(Decoder& d);
SummaryOffset decode_summary_offset(Decoder& d);

// One record inside a decompressed chunk (offsets relative to the chunk's records).
struct InnerRecord {
  uint8_t opcode;
  uint64_t offset;
  const uint8_t* content;
  uint64_t content_size;
};
// Walks the records of a decompressed chunk; a record running past the end throws FormatError.
class ChunkRecords {
 public:
  ChunkRecords(const std::string& path, uint64_t chunk_offset, const uint8_t* data, size_t size)
      : path_(path), chunk_offset_(chunk_offset), data_(data), size_(size) {}
  bool next(InnerRecord& out);
  RecordPlace place(const InnerRecord& r) const { return {&path_, r.opcode, r.offset, chunk_offset_}; }
  void rewind() { pos_ = 0; }

 private:
  [[noreturn]] void fail(const std::string& what) const;
  const std::string& path_;
  uint64_t chunk_offset_;
  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
};

// ---- The input file -------------------------------------------------------------------------

// A read-only file with positioned reads; errors name the path and the offset.
class InputFile {
 public:
  explicit InputFile(const std::string& path);
  ~InputFile();
  InputFile(const InputFile&) = delete;
  InputFile& operator=(const InputFile&) = delete;
  const std::string& path() const { return path_; }
  uint64_t size() const { return size_; }
  // Reads exactly n bytes at offset; throws McapError on an I/O error or short read.
  void read_at(uint64_t offset, void* dst, size_t n) const;
  void read_at(uint64_t offset, std::vector<uint8_t>& dst, size_t n) const {
    dst.resize(n);
    read_at(offset, dst.data(), n);
  }
  // CRC-32 of the bytes [begin, end), read in blocks.
  uint32_t crc_of_range(uint64_t begin, uint64_t end) const;

 private:
  std::string path_;
  int fd_ = -1;
  uint64_t size_ = 0;
};

// A record's prefix in the file.
struct RecordHead {
  uint8_t opcode = 0;
  uint64_t offset = 0;          // of the opcode
  uint64_t content_length = 0;
  uint64_t content_offset() const { return offset + kRecordPrefixBytes; }
  uint64_t end() const { return offset + kRecordPrefixBytes + content_length; }
};
// Reads the prefix of the record at `offset` in a region ending at `limit`. Returns false (and
// fills `why`, "truncated record at offset N (...)") when the prefix or the content would run
// past `limit`.
bool read_record_head(const InputFile& file, uint64_t offset, uint64_t limit, RecordHead& head, std::string& why);

// Checks the magic and the Header at the start of `file`; returns the offset after the Header.
// Throws McapError: empty, not MCAP, or truncated inside the header.
uint64_t read_magic_and_header(const InputFile& file, std::string& profile, std::string& library);

// Decompresses (or copies) a chunk's records into `out` and checks uncompressed_size and
// uncompressed_crc; throws FormatError ("chunk CRC mismatch at offset N ...", "chunk at offset N:
// zstd: ...").
struct ZstdDctxDeleter {
  void operator()(ZSTD_DCtx* c) const { ZSTD_freeDCtx(c); }
};
using ZstdDctx = std::unique_ptr<ZSTD_DCtx, ZstdDctxDeleter>;
void decompress_chunk(const std::string& path, uint64_t chunk_offset, const ChunkRecord& chunk, ZSTD_DCtx* dctx,
                      std::vector<uint8_t>& out);

}  // namespace ttvla::mcap::detail
