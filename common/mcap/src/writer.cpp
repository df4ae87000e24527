// mcap::Writer: messages stream into the open chunk (through zstd as they arrive, or into a buffer
// when uncompressed); a full chunk is written with its message indexes; close() adds Data End, the
// summary and the footer (layout in mcap.h).
#define ZSTD_STATIC_LINKING_ONLY  // ZSTD_getCParams: a level's own parameters (exported by libzstd)
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>

#include "records.h"

namespace ttvla::mcap {

using namespace detail;

namespace {

struct ZstdCctxDeleter {
  void operator()(ZSTD_CCtx* c) const { ZSTD_freeCCtx(c); }
};

}  // namespace

struct Writer::State {
  std::string path;
  WriterOptions options;
  int fd = -1;
  uint64_t offset = 0;     // bytes handed to the OS
  uint32_t data_crc = 0;   // CRC-32 of everything written so far (the data section, until close())
  bool closed = false;
  bool failed = false;     // a write failed: the file is incomplete, only recover() can use it

  std::map<uint16_t, Schema> schemas;
  std::map<uint16_t, Channel> channels;
  Statistics stats;
  std::vector<ChunkIndex> chunk_indexes;

  // The open chunk: the size and CRC of its uncompressed Message records, the records themselves
  // (uncompressed chunks) or the zstd stream so far (`compressed[0, compressed_bytes)`), their
  // index per channel (log time, offset in the uncompressed records) and its time range.
  // Compressing as messages arrive, while their bytes are still in cache, costs one pass over
  // them; the chunk is never held uncompressed.
  uint64_t chunk_bytes = 0;
  uint64_t chunked_bytes = 0;  // over all chunks
  uint32_t chunk_crc = 0;
  std::vector<uint8_t> chunk;
  std::vector<uint8_t> compressed;  // grows to the largest chunk's compressed size, never shrinks
  size_t compressed_bytes = 0;
  std::map<uint16_t, std::vector<std::pair<uint64_t, uint64_t>>> chunk_message_index;
  uint64_t chunk_start_time_ns = 0, chunk_end_time_ns = 0;

  std::vector<uint8_t> scratch;  // a record (or several) being encoded
  std::unique_ptr<ZSTD_CCtx, ZstdCctxDeleter> cctx;

  ~State() {
    if (fd >= 0) ::close(fd);
  }

  std::string where() const { return "mcap " + path + ": "; }

  void check_open(const char* call) const {
    if (closed) throw std::logic_error(where() + call + " after close()");
    if (failed) throw McapError(where() + call + " after an earlier write failure (the file is incomplete; recover() can salvage it)");
  }

  void emit(const uint8_t* data, size_t n) {
    assert(fd >= 0 && !failed);
    data_crc = crc32_update(data_crc, data, n);
    for (size_t done = 0; done < n;) {
      const ssize_t r = ::write(fd, data + done, n - done);
      if (r < 0 && errno == EINTR) continue;
      if (r < 0) {
        failed = true;
        throw McapError(where() + "write of " + std::to_string(n) + " bytes at offset " + std::to_string(offset + done) +
                        " failed: " + std::strerror(errno));
      }
      done += static_cast<size_t>(r);
    }
    offset += n;
  }
  void emit(const std::vector<uint8_t>& bytes) { emit(bytes.data(), bytes.size()); }

  void sync() {
    if (::fdatasync(fd) != 0) {
      failed = true;
      throw McapError(where() + "fdatasync failed at offset " + std::to_string(offset) + ": " + std::strerror(errno));
    }
  }

  void write_schema(const Schema& schema) {
    scratch.clear();
    Encoder e(scratch);
    encode_schema(e, schema);
    emit(scratch);
    schemas[schema.id] = schema;
    stats.schema_count = static_cast<uint16_t>(schemas.size());
  }

  void write_channel(const Channel& channel) {
    scratch.clear();
    Encoder e(scratch);
    encode_channel(e, channel);
    emit(scratch);
    channels[channel.id] = channel;
    stats.channel_count = static_cast<uint32_t>(channels.size());
  }

  // Runs the chunk's zstd stream over `n` input bytes (`end`: and finishes the frame).
  void compress(const uint8_t* data, size_t n, bool end) {
    ZSTD_inBuffer in{data, n, 0};
    while (true) {
      const size_t room = ZSTD_compressBound(in.size - in.pos) + ZSTD_CStreamOutSize();
      if (compressed.size() - compressed_bytes < room) compressed.resize(std::max(compressed_bytes + room, 2 * compressed.size()));
      ZSTD_outBuffer out{compressed.data(), compressed.size(), compressed_bytes};
      const size_t left = ZSTD_compressStream2(cctx.get(), &out, &in, end ? ZSTD_e_end : ZSTD_e_continue);
      if (ZSTD_isError(left)) {
        failed = true;  // the chunk's stream is broken; what is on disk stays readable
        throw McapError(where() + "zstd compression of a chunk failed: " + ZSTD_getErrorName(left));
      }
      compressed_bytes = out.pos;
      if (end ? left == 0 : in.pos == in.size) return;
    }
  }

  // Appends uncompressed records to the open chunk.
  void append_to_chunk(const uint8_t* data, size_t n) {
    if (n == 0) return;
    chunk_crc = crc32_update(chunk_crc, data, n);
    chunk_bytes += n;
    chunked_bytes += n;
    if (options.compress)
      compress(data, n, false);
    else
      chunk.insert(chunk.end(), data, data + n);
  }

  // Writes the open chunk and its message indexes; no-op when it holds no message.
  void close_chunk() {
    if (chunk_bytes == 0) return;
    const uint8_t* records = chunk.data();
    size_t records_size = chunk.size();
    const std::string compression = options.compress ? "zstd" : "";
    if (options.compress) {
      compress(nullptr, 0, true);
      records = compressed.data();
      records_size = compressed_bytes;
    }

    ChunkIndex index;
    index.message_start_time_ns = chunk_start_time_ns;
    index.message_end_time_ns = chunk_end_time_ns;
    index.chunk_start_offset = offset;
    index.compression = compression;
    index.compressed_size = records_size;
    index.uncompressed_size = chunk_bytes;

    // The Chunk record: its fixed fields here, the (large) records written straight from their buffer.
    const uint64_t content_length = 8 + 8 + 8 + 4 + (4 + compression.size()) + 8 + records_size;
    scratch.clear();
    Encoder e(scratch);
    e.u8(kChunk);
    e.u64(content_length);
    e.u64(chunk_start_time_ns);
    e.u64(chunk_end_time_ns);
    e.u64(chunk_bytes);
    e.u32(chunk_crc);
    e.string(compression);
    e.u64(records_size);
    emit(scratch);
    emit(records, records_size);
    index.chunk_length = kRecordPrefixBytes + content_length;
    assert(offset == index.chunk_start_offset + index.chunk_length);

    // One Message Index per channel in the chunk, in channel order, all in one write.
    scratch.clear();
    for (auto& [channel_id, entries] : chunk_message_index) {
      if (entries.empty()) continue;
      index.message_index_offsets[channel_id] = offset + scratch.size();
      const size_t at = e.begin_record(kMessageIndex);
      e.u16(channel_id);
      const size_t array_at = e.begin_u32_length();
      for (const auto& [log_time_ns, message_offset] : entries) {
        e.u64(log_time_ns);
        e.u64(message_offset);
      }
      e.end_u32_length(array_at);
      e.end_record(at);
      entries.clear();
    }
    index.message_index_length = scratch.size();
    emit(scratch);

    chunk_indexes.push_back(std::move(index));
    stats.chunk_count = static_cast<uint32_t>(chunk_indexes.size());
    chunk.clear();
    chunk_bytes = 0;
    chunk_crc = 0;
    compressed_bytes = 0;
  }
};

Writer::Writer(const std::string& path, WriterOptions options) : state_(std::make_unique<State>()) {
  State& s = *state_;
  s.path = path;
  s.options = std::move(options);
  if (s.options.compress) {
    s.cctx.reset(ZSTD_createCCtx());
    if (!s.cctx) throw McapError(s.where() + "cannot create a zstd context");
    ZSTD_CCtx_setParameter(s.cctx.get(), ZSTD_c_compressionLevel, s.options.zstd_level);
    // A window over the whole chunk: camera frames repeat much of the frame before them, and a
    // frame's camera view repeats its observation's pixels, both further back than the level's
    // own window (WriterOptions says why the hash table is larger too).
    int window_log = 10;
    while (window_log < 27 && (size_t{1} << window_log) < s.options.chunk_size_bytes) ++window_log;
    ZSTD_CCtx_setParameter(s.cctx.get(), ZSTD_c_windowLog, window_log);
    const ZSTD_compressionParameters levels_own = ZSTD_getCParams(s.options.zstd_level, s.options.chunk_size_bytes, 0);
    if (s.options.min_hash_log > static_cast<int>(levels_own.hashLog))
      ZSTD_CCtx_setParameter(s.cctx.get(), ZSTD_c_hashLog,
                             std::min(s.options.min_hash_log, ZSTD_cParam_getBounds(ZSTD_c_hashLog).upperBound));
    ZSTD_CCtx_setParameter(s.cctx.get(), ZSTD_c_enableLongDistanceMatching, s.options.long_distance_matching ? 1 : 0);
  }
  s.fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (s.fd < 0) throw McapError(s.where() + "cannot create: " + std::strerror(errno));
  if (!s.options.compress) s.chunk.reserve(std::min<size_t>(s.options.chunk_size_bytes, size_t(64) << 20) + 1024);
  s.scratch.clear();
  Encoder e(s.scratch);
  e.raw(kMagic, kMagicBytes);
  encode_header(e, s.options.profile, s.options.library);
  s.emit(s.scratch);
}

Writer::~Writer() {
  if (!state_->closed) {
    try {
      close();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "ttvla::mcap::Writer: closing %s failed: %s\n", state_->path.c_str(), e.what());
    }
  }
}

uint16_t Writer::add_schema(const std::string& name, const std::string& encoding, const std::string& data) {
  State& s = *state_;
  s.check_open("add_schema()");
  const uint32_t id = s.schemas.empty() ? 1 : s.schemas.rbegin()->first + 1u;
  if (id > UINT16_MAX) throw std::length_error(s.where() + "no schema id left (ids are u16)");
  s.write_schema({static_cast<uint16_t>(id), name, encoding, data});
  return static_cast<uint16_t>(id);
}

uint16_t Writer::add_schema(const Schema& schema) {
  State& s = *state_;
  s.check_open("add_schema()");
  if (schema.id == 0) throw std::invalid_argument(s.where() + "schema id 0 is reserved");
  const auto it = s.schemas.find(schema.id);
  if (it != s.schemas.end()) {
    if (it->second == schema) return schema.id;
    throw std::invalid_argument(s.where() + "schema id " + std::to_string(schema.id) + " was added with other content");
  }
  s.write_schema(schema);
  return schema.id;
}

uint16_t Writer::add_channel(uint16_t schema_id, const std::string& topic, const std::string& message_encoding,
                             const std::map<std::string, std::string>& metadata) {
  State& s = *state_;
  s.check_open("add_channel()");
  const uint32_t id = s.channels.empty() ? 1 : s.channels.rbegin()->first + 1u;
  if (id > UINT16_MAX) throw std::length_error(s.where() + "no channel id left (ids are u16)");
  return add_channel(Channel{static_cast<uint16_t>(id), schema_id, topic, message_encoding, metadata});
}

uint16_t Writer::add_channel(const Channel& channel) {
  State& s = *state_;
  s.check_open("add_channel()");
  if (channel.id == 0) throw std::invalid_argument(s.where() + "channel id 0 is not allowed");
  if (channel.schema_id != 0 && s.schemas.count(channel.schema_id) == 0)
    throw std::invalid_argument(s.where() + "channel " + channel.topic + " names unknown schema id " +
                                std::to_string(channel.schema_id));
  const auto it = s.channels.find(channel.id);
  if (it != s.channels.end()) {
    if (it->second == channel) return channel.id;
    throw std::invalid_argument(s.where() + "channel id " + std::to_string(channel.id) + " was added with other content");
  }
  s.write_channel(channel);
  return channel.id;
}

void Writer::write(uint16_t channel_id, uint32_t sequence, uint64_t log_time_ns, uint64_t publish_time_ns,
                   const uint8_t* data, size_t size) {
  write(channel_id, sequence, log_time_ns, publish_time_ns, data, size, nullptr, 0);
}

void Writer::write(uint16_t channel_id, uint32_t sequence, uint64_t log_time_ns, uint64_t publish_time_ns,
                   const uint8_t* head, size_t head_size, const uint8_t* tail, size_t tail_size) {
  State& s = *state_;
  s.check_open("write()");
  if (s.channels.count(channel_id) == 0)
    throw std::invalid_argument(s.where() + "write() on unknown channel id " + std::to_string(channel_id));
  if ((head_size > 0 && head == nullptr) || (tail_size > 0 && tail == nullptr))
    throw std::invalid_argument(s.where() + "write() with null data of non-zero size");

  if (s.chunk_bytes == 0) {
    s.chunk_start_time_ns = s.chunk_end_time_ns = log_time_ns;
  } else {
    s.chunk_start_time_ns = std::min(s.chunk_start_time_ns, log_time_ns);
    s.chunk_end_time_ns = std::max(s.chunk_end_time_ns, log_time_ns);
  }
  s.chunk_message_index[channel_id].emplace_back(log_time_ns, s.chunk_bytes);
  s.scratch.clear();
  Encoder e(s.scratch);
  e.u8(kMessage);
  e.u64(kMessageHeaderBytes + head_size + tail_size);
  e.u16(channel_id);
  e.u32(sequence);
  e.u64(log_time_ns);
  e.u64(publish_time_ns);
  s.append_to_chunk(s.scratch.data(), s.scratch.size());
  s.append_to_chunk(head, head_size);
  s.append_to_chunk(tail, tail_size);

  Statistics& st = s.stats;
  if (st.message_count == 0) {
    st.message_start_time_ns = st.message_end_time_ns = log_time_ns;
  } else {
    st.message_start_time_ns = std::min(st.message_start_time_ns, log_time_ns);
    st.message_end_time_ns = std::max(st.message_end_time_ns, log_time_ns);
  }
  ++st.message_count;
  ++st.channel_message_counts[channel_id];

  if (s.chunk_bytes >= s.options.chunk_size_bytes) s.close_chunk();
}

void Writer::flush() {
  State& s = *state_;
  s.check_open("flush()");
  s.close_chunk();
  if (s.options.sync_on_flush) s.sync();
}

void Writer::close() {
  State& s = *state_;
  if (s.closed) return;
  if (s.failed) {
    s.closed = true;
    ::close(s.fd);
    s.fd = -1;
    throw McapError(s.where() + "close() after an earlier write failure: the file has no summary (recover() can salvage it)");
  }
  s.close_chunk();

  s.scratch.clear();
  Encoder e(s.scratch);
  const size_t data_end_at = e.begin_record(kDataEnd);
  e.u32(s.data_crc);
  e.end_record(data_end_at);
  s.emit(s.scratch);

  // Summary: each group's position is noted for its Summary Offset record.
  const uint64_t summary_start = s.offset;
  std::vector<uint8_t> summary;
  Encoder se(summary);
  std::vector<SummaryOffset> groups;
  auto group = [&](uint8_t opcode, auto&& encode_all) {
    const size_t start = summary.size();
    encode_all();
    if (summary.size() > start) groups.push_back({opcode, summary_start + start, summary.size() - start});
  };
  group(kSchema, [&] {
    for (const auto& [id, schema] : s.schemas) encode_schema(se, schema);
  });
  group(kChannel, [&] {
    for (const auto& [id, channel] : s.channels) encode_channel(se, channel);
  });
  group(kStatistics, [&] { encode_statistics(se, s.stats); });
  group(kChunkIndex, [&] {
    for (const auto& index : s.chunk_indexes) encode_chunk_index(se, index);
  });
  const uint64_t summary_offset_start = summary_start + summary.size();
  for (const SummaryOffset& g : groups) {
    const size_t at = se.begin_record(kSummaryOffset);
    se.u8(g.group_opcode);
    se.u64(g.group_start);
    se.u64(g.group_length);
    se.end_record(at);
  }
  se.u8(kFooter);
  se.u64(kFooterContentBytes);
  se.u64(summary_start);
  se.u64(summary_offset_start);
  // The summary CRC covers the summary, the summary offsets and the footer up to this field.
  se.u32(crc32_of(summary.data(), summary.size()));
  se.raw(kMagic, kMagicBytes);
  s.emit(summary);
  if (s.options.sync_on_flush) s.sync();

  const int fd = s.fd;
  s.fd = -1;
  s.closed = true;
  if (::close(fd) != 0) throw McapError(s.where() + "close failed: " + std::strerror(errno));
}

const Statistics& Writer::statistics() const { return state_->stats; }

uint64_t Writer::bytes_written() const { return state_->offset; }
uint64_t Writer::chunked_bytes() const { return state_->chunked_bytes; }

}  // namespace ttvla::mcap
