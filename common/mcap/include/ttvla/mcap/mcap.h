// MCAP (https://mcap.dev, spec version 1) files: the recorder's on-disk log of DDS samples, read
// back by our tools and by the reference readers (@mcap/core, Foxglove). No DDS in here: a
// message is a channel id, a sequence number, two timestamps and opaque bytes.
//
// Layout written (all integers little-endian; a record is opcode u8, content length u64, content;
// string = u32 length + UTF-8 bytes; Map / Array = u32 byte length of what follows, then entries):
//   magic        89 'M' 'C' 'A' 'P' '0' '\r' '\n'
//   Header  0x01 profile string, library string
//   data section, in the order of the calls:
//     Schema  0x03 id u16, name string, encoding string, data (u32 length + bytes)
//     Channel 0x04 id u16, schema_id u16 (0: none), topic string, message_encoding string,
//                  metadata Map<string, string>
//     Chunk   0x06 message_start_time u64, message_end_time u64, uncompressed_size u64,
//                  uncompressed_crc u32 (CRC-32 of the uncompressed records), compression string
//                  ("zstd" or ""), records (u64 length + bytes): Message records only, each
//                  Message 0x05 channel_id u16, sequence u32, log_time u64, publish_time u64,
//                  data = the rest of the record
//     Message Index 0x07 after each chunk, one per channel in it: channel_id u16,
//                  Array<(log_time u64, offset u64)>, offset = the Message record's position in
//                  the chunk's uncompressed records
//   Data End 0x0F data_section_crc u32: CRC-32 of every byte before this record (magic included)
//   summary section: Schema*, Channel*, Statistics 0x0B (see Statistics), Chunk Index 0x08*
//     (see ChunkIndex)
//   summary offset section: Summary Offset 0x0E (group_opcode u8, group_start u64, group_length
//     u64), one per group of the summary
//   Footer 0x02  summary_start u64, summary_offset_start u64, summary_crc u32 (CRC-32 of the bytes
//                from summary_start through the footer's summary_offset_start field)
//   magic
// Times are nanoseconds; which clock is the caller's business (the recorder uses the sample's
// source timestamp as publish time and its reception time as log time).
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace ttvla::mcap {

// Malformed, truncated or corrupt input, or an I/O failure; what() names the file, the byte offset
// and what was wrong.
class McapError : public std::runtime_error {
 public:
  using runtime_error::runtime_error;
};

struct Schema {
  uint16_t id = 0;  // 0 is reserved ("no schema")
  std::string name;
  std::string encoding;  // e.g. "omgidl", "ros2msg", "jsonschema"
  std::string data;      // the schema text or bytes
  bool operator==(const Schema& o) const {
    return id == o.id && name == o.name && encoding == o.encoding && data == o.data;
  }
};

struct Channel {
  uint16_t id = 0;
  uint16_t schema_id = 0;  // 0: schemaless
  std::string topic;
  std::string message_encoding;  // e.g. "cdr", "json"
  std::map<std::string, std::string> metadata;
  bool operator==(const Channel& o) const {
    return id == o.id && schema_id == o.schema_id && topic == o.topic &&
           message_encoding == o.message_encoding && metadata == o.metadata;
  }
};

// Statistics 0x0B: message_count u64, schema_count u16, channel_count u32, attachment_count u32,
// metadata_count u32, chunk_count u32, message_start_time u64, message_end_time u64,
// channel_message_counts Map<u16, u64>.
struct Statistics {
  uint64_t message_count = 0;
  uint16_t schema_count = 0;
  uint32_t channel_count = 0;
  uint32_t attachment_count = 0;
  uint32_t metadata_count = 0;
  uint32_t chunk_count = 0;
  uint64_t message_start_time_ns = 0;  // earliest log time (0 without messages)
  uint64_t message_end_time_ns = 0;    // latest log time
  std::map<uint16_t, uint64_t> channel_message_counts;
  bool operator==(const Statistics& o) const {
    return message_count == o.message_count && schema_count == o.schema_count &&
           channel_count == o.channel_count && attachment_count == o.attachment_count &&
           metadata_count == o.metadata_count && chunk_count == o.chunk_count &&
           message_start_time_ns == o.message_start_time_ns &&
           message_end_time_ns == o.message_end_time_ns &&
           channel_message_counts == o.channel_message_counts;
  }
};

// Chunk Index 0x08 (summary): message_start_time u64, message_end_time u64, chunk_start_offset u64,
// chunk_length u64, message_index_offsets Map<u16, u64>, message_index_length u64, compression
// string, compressed_size u64, uncompressed_size u64.
struct ChunkIndex {
  uint64_t message_start_time_ns = 0;
  uint64_t message_end_time_ns = 0;
  uint64_t chunk_start_offset = 0;  // file offset of the Chunk record's opcode
  uint64_t chunk_length = 0;        // the whole Chunk record, opcode and length included
  std::map<uint16_t, uint64_t> message_index_offsets;  // channel -> file offset of its Message Index
  uint64_t message_index_length = 0;  // bytes of all Message Index records after the chunk
  std::string compression;
  uint64_t compressed_size = 0;    // bytes of the records field as stored
  uint64_t uncompressed_size = 0;  // bytes of the records once decompressed
};

// A message as read back; `data` points into the reader's current chunk buffer and is valid until
// the next call on the reader.
struct MessageView {
  uint16_t channel_id;
  uint32_t sequence;
  uint64_t log_time_ns;
  uint64_t publish_time_ns;
  const uint8_t* data;
  size_t size;
};

struct WriterOptions {
  std::string profile;                // header profile ("" = none)
  std::string library = "ttvla";      // header library string
  size_t chunk_size_bytes = 4 << 20;  // a chunk is closed when its uncompressed records reach this
  bool compress = true;               // zstd chunks; false writes compression ""
  int zstd_level = 1;
  // The match finder's hash table has at least 2^min_hash_log entries (the level's own size if
  // larger), over a window of the whole chunk. Camera frames repeat most of the frame before them
  // (and a frame's camera view repeats its pixels), ~1 MB back: a table of 2^17 entries (512 KiB)
  // keeps enough of those positions to find one match per changed region, and zstd's repeat
  // offsets carry it across the rest. 0 keeps the level's own size (2^14 at level 1: too small to
  // reach the frame before). Readers need no option for either setting.
  int min_hash_log = 17;
  // zstd's long-distance matcher: on camera frames no smaller and ~1.8x slower than the hash
  // table above (docs/notes/2026-12-results-history.md), so off by default.
  bool long_distance_matching = false;
  bool sync_on_flush = false;  // flush() also fdatasync()s: survives power loss, not just a crash
};

class Writer {
 public:
  // Creates (truncates) `path` and writes magic + Header. Throws McapError on I/O failure.
  explicit Writer(const std::string& path, WriterOptions options = {});
  ~Writer();  // close() if not closed; never throws (logs to stderr on failure)
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  // Schemas and channels are written into the data section at once (outside chunks, so before
  // any message that uses them) and again in the summary. Ids start at 1 (the next id is one more
  // than the largest so far). Throws std::invalid_argument for an unknown schema_id (0 = none).
  uint16_t add_schema(const std::string& name, const std::string& encoding, const std::string& data);
  uint16_t add_channel(uint16_t schema_id, const std::string& topic, const std::string& message_encoding,
                       const std::map<std::string, std::string>& metadata = {});
  // The same keeping the given id (copying a file, as recover() does). Throws
  // std::invalid_argument for id 0 or an id already added with different content; adding the same
  // record again is a no-op.
  uint16_t add_schema(const Schema& schema);
  uint16_t add_channel(const Channel& channel);

  // Appends one message to the open chunk (closing the chunk when full). Throws
  // std::invalid_argument for an unknown channel.
  void write(uint16_t channel_id, uint32_t sequence, uint64_t log_time_ns, uint64_t publish_time_ns,
             const uint8_t* data, size_t size);
  // The same for a message whose bytes are `head` followed by `tail`, without joining them first
  // (a camera view whose pixels stay where they are).
  void write(uint16_t channel_id, uint32_t sequence, uint64_t log_time_ns, uint64_t publish_time_ns,
             const uint8_t* head, size_t head_size, const uint8_t* tail, size_t tail_size);
  // Closes the open chunk (compressed, with its message indexes) and hands it to the OS (write(2),
  // no user-space buffer), so a process killed after this loses nothing written before; with
  // sync_on_flush also fdatasync(2).
  void flush();
  // Closes the open chunk, writes Data End (with the data section CRC), the summary (schemas,
  // channels, statistics, chunk indexes, summary offsets) and the Footer (with the summary CRC),
  // then the closing magic. Idempotent.
  void close();

  const Statistics& statistics() const;
  uint64_t bytes_written() const;  // bytes handed to the OS so far (the open chunk not included)
  uint64_t chunked_bytes() const;  // uncompressed record bytes put into chunks so far (the open one included)

 private:
  struct State;
  std::unique_ptr<State> state_;
};

// Reads a complete MCAP file. The constructor checks both magics, the header and the footer and
// reads the summary (schemas, channels, statistics, chunk indexes; its CRC is checked when the
// footer holds one); a file without a footer (truncated, e.g. a recorder killed mid-run) throws
// McapError saying it is truncated and that recover() can salvage its complete chunks. A file
// without a summary is scanned once for its schemas, channels and statistics.
class Reader {
 public:
  explicit Reader(const std::string& path);
  ~Reader();
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  const std::string& profile() const;
  const std::string& library() const;
  const std::map<uint16_t, Schema>& schemas() const;
  const std::map<uint16_t, Channel>& channels() const;
  const Statistics& statistics() const;  // from the summary's Statistics record
  const std::vector<ChunkIndex>& chunk_indexes() const;  // from the summary, in file order

  // Messages in file order, reading the data section sequentially chunk by chunk (decompressing
  // one chunk at a time, bounded memory); also handles Message records outside chunks. Returns
  // false at Data End. Verifies each chunk's uncompressed CRC (when non-zero) and throws McapError
  // on mismatch; a later call goes on after the bad record.
  bool next(MessageView& out);
  void rewind();  // back to the first record after the header

  // Full check: data section CRC (Data End), summary CRC (Footer), every chunk CRC, that message
  // indexes point at the messages, that the chunk indexes and summary offsets point at their
  // records, that the summary's schemas and channels are those of the data section, and that the
  // statistics' counts equal what the data section holds. Throws McapError naming the first
  // problem. Independent of next()'s position.
  void verify();

 private:
  struct State;
  std::unique_ptr<State> state_;
};

struct RecoverReport {
  uint64_t chunks_recovered = 0;
  uint64_t messages_recovered = 0;  // in chunks and outside them
  uint64_t bytes_dropped = 0;  // bytes of `in` after the last complete record (0 when Data End was reached)
  std::string stop_reason;  // why scanning stopped ("end of data section", "truncated record at offset N", "chunk CRC mismatch at offset N", ...)
};

// Scans `in` from the start (no summary needed): keeps schemas, channels and every complete chunk
// (and loose messages) whose CRC checks, stops at the first truncated or corrupt record, and
// writes them to `out` as a complete, indexed file (ids kept; one output chunk per input chunk
// unless options.chunk_size_bytes splits it; the header profile is the input's unless
// options.profile is set). Attachments and metadata are not copied. Throws McapError when `in`
// does not even start with the magic and a header, std::invalid_argument when `out` is `in`.
RecoverReport recover(const std::string& in, const std::string& out, WriterOptions options = {});

}  // namespace ttvla::mcap
