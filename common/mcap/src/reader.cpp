// mcap::Reader: opens a complete file through its footer and summary, iterates the data section one
// chunk at a time, and verify() re-derives everything the summary claims from the data section.
#include <algorithm>
#include <optional>

#include "records.h"

namespace ttvla::mcap {

using namespace detail;

namespace {

// What a pass over the data section finds (verify(), and files without a summary).
struct DataSection {
  std::map<uint16_t, Schema> schemas;
  std::map<uint16_t, Channel> channels;
  Statistics stats;
  std::vector<ChunkIndex> chunks;  // as the chunk records and their message indexes say
  bool has_data_end = false;
  uint64_t data_end_offset = 0;
  uint64_t data_end_record_end = 0;
  uint32_t data_section_crc = 0;
};

// A chunk's messages, for checking its message indexes: (offset in the records, channel, log time).
struct ChunkMessage {
  uint64_t offset;
  uint16_t channel_id;
  uint64_t log_time_ns;
};

}  // namespace

struct Reader::State {
  InputFile file;
  std::string profile, library;
  uint64_t data_start = 0;     // first record after the Header
  uint64_t data_limit = 0;     // end of the data section: summary_start, else the footer
  uint64_t footer_offset = 0;
  Footer footer;
  std::map<uint16_t, Schema> schemas;
  std::map<uint16_t, Channel> channels;
  Statistics stats;
  std::vector<ChunkIndex> chunk_indexes;
  std::vector<SummaryOffset> summary_offsets;
  std::vector<RecordHead> summary_records;  // every record of the summary and summary offset sections
  bool summary_has_schemas = false, summary_has_channels = false, summary_has_statistics = false;
  uint64_t statistics_offset = 0;

  // next()'s cursor.
  uint64_t position = 0;
  bool at_data_end = false;
  std::vector<uint8_t> record;  // content of the current Chunk or loose Message record
  std::vector<uint8_t> chunk;   // the current chunk's uncompressed records
  std::optional<ChunkRecords> in_chunk;
  ZstdDctx dctx{ZSTD_createDCtx()};

  explicit State(const std::string& path) : file(path) {}
  const std::string& path() const { return file.path(); }
  [[noreturn]] void fail(const std::string& detail) const { throw FormatError(path(), detail); }

  void open();
  void read_summary();
  void read_record_content(const RecordHead& head, std::vector<uint8_t>& out) const {
    file.read_at(head.content_offset(), out, static_cast<size_t>(head.content_length));
  }
  DataSection scan_data_section(bool strict);
};

void Reader::State::open() {
  if (!dctx) throw McapError("mcap " + path() + ": cannot create a zstd context");
  data_start = read_magic_and_header(file, profile, library);
  const uint64_t size = file.size();
  const std::string recover_hint = "; recover() can salvage its complete chunks";

  uint8_t tail[kMagicBytes];
  const bool room_for_footer = size >= data_start + kFooterRecordBytes + kMagicBytes;
  if (room_for_footer) file.read_at(size - kMagicBytes, tail, kMagicBytes);
  if (!room_for_footer || std::memcmp(tail, kMagic, kMagicBytes) != 0)
    throw McapError("mcap " + path() + ": truncated: its " + std::to_string(size) +
                    " bytes do not end with a Footer and the closing magic (a recorder killed mid-run?)" + recover_hint);

  footer_offset = size - kMagicBytes - kFooterRecordBytes;
  uint8_t footer_bytes[kFooterRecordBytes];
  file.read_at(footer_offset, footer_bytes, sizeof(footer_bytes));
  uint64_t footer_length;
  std::memcpy(&footer_length, footer_bytes + 1, 8);
  if (footer_bytes[0] != kFooter || footer_length != kFooterContentBytes)
    throw McapError("mcap " + path() + ": no Footer record at offset " + std::to_string(footer_offset) +
                    " before the closing magic (found " + opcode_name(footer_bytes[0]) + " with content length " +
                    std::to_string(footer_length) + "): truncated or corrupt" + recover_hint);
  Decoder d(footer_bytes + kRecordPrefixBytes, kFooterContentBytes, {&path(), kFooter, footer_offset});
  footer = decode_footer(d);

  if (footer.summary_start != 0) {
    read_summary();
    data_limit = footer.summary_start;
  } else {
    data_limit = footer_offset;
  }
  position = data_start;

  // Without a summary (allowed by the spec, though our writer always writes one) the data section
  // is the only source.
  if (!summary_has_schemas || !summary_has_channels || !summary_has_statistics) {
    DataSection found = scan_data_section(false);
    if (!summary_has_schemas) schemas = std::move(found.schemas);
    if (!summary_has_channels) channels = std::move(found.channels);
    if (!summary_has_statistics) stats = found.stats;
  }
}

void Reader::State::read_summary() {
  const uint64_t start = footer.summary_start;
  const std::string footer_at = "Footer at offset " + std::to_string(footer_offset) + ": ";
  if (start < data_start || start > footer_offset)
    fail(footer_at + "summary_start " + std::to_string(start) + " is outside the file's sections [" +
         std::to_string(data_start) + ", " + std::to_string(footer_offset) + "]");
  if (footer.summary_offset_start != 0 &&
      (footer.summary_offset_start < start || footer.summary_offset_start > footer_offset))
    fail(footer_at + "summary_offset_start " + std::to_string(footer.summary_offset_start) +
         " is outside the summary [" + std::to_string(start) + ", " + std::to_string(footer_offset) + "]");

  // The summary plus the footer up to its summary_crc field: what the CRC covers.
  std::vector<uint8_t> bytes;
  const uint64_t summary_size = footer_offset - start;
  file.read_at(start, bytes, static_cast<size_t>(summary_size + kRecordPrefixBytes + 16));
  if (footer.summary_crc != 0) {
    const uint32_t computed = crc32_of(bytes.data(), bytes.size());
    if (computed != footer.summary_crc)
      fail("summary CRC mismatch: the Footer at offset " + std::to_string(footer_offset) + " says " +
           hex32(footer.summary_crc) + ", the " + std::to_string(bytes.size()) + " bytes from offset " +
           std::to_string(start) + " compute " + hex32(computed));
  }

  for (uint64_t pos = 0; pos < summary_size;) {
    const uint64_t offset = start + pos;
    if (summary_size - pos < kRecordPrefixBytes)
      fail("summary record at offset " + std::to_string(offset) + ": its 9-byte prefix runs into the Footer");
    RecordHead head;
    head.opcode = bytes[pos];
    head.offset = offset;
    std::memcpy(&head.content_length, bytes.data() + pos + 1, 8);
    if (head.content_length > summary_size - pos - kRecordPrefixBytes)
      fail("summary " + opcode_name(head.opcode) + " record at offset " + std::to_string(offset) +
           ": content length " + std::to_string(head.content_length) + " runs into the Footer at offset " +
           std::to_string(footer_offset));
    Decoder d(bytes.data() + pos + kRecordPrefixBytes, head.content_length, {&path(), head.opcode, offset});
    switch (head.opcode) {
      case kSchema: {
        Schema s = decode_schema(d);
        const uint16_t id = s.id;
        schemas[id] = std::move(s);
        summary_has_schemas = true;
        break;
      }
      case kChannel: {
        Channel c = decode_channel(d);
        const uint16_t id = c.id;
        channels[id] = std::move(c);
        summary_has_channels = true;
        break;
      }
      case kStatistics:
        stats = decode_statistics(d);
        summary_has_statistics = true;
        statistics_offset = offset;
        break;
      case kChunkIndex:
        chunk_indexes.push_back(decode_chunk_index(d));
        break;
      case kSummaryOffset:
        summary_offsets.push_back(decode_summary_offset(d));
        break;
      default:
        break;  // attachment / metadata indexes, unknown opcodes: skipped, as the spec asks
    }
    summary_records.push_back(head);
    pos += kRecordPrefixBytes + head.content_length;
  }
}

DataSection Reader::State::scan_data_section(bool strict) {
  DataSection out;
  Statistics& st = out.stats;
  std::vector<uint8_t> content, records;
  std::vector<ChunkMessage> chunk_messages;  // of the last chunk, while its message indexes follow
  ChunkIndex* last_chunk = nullptr;          // the chunk whose message indexes may follow
  auto count_message = [&](uint16_t channel_id, uint64_t log_time_ns, const std::string& where) {
    if (strict && out.channels.count(channel_id) == 0)
      fail(where + ": message on channel " + std::to_string(channel_id) + ", which no earlier Channel record defines");
    if (st.message_count == 0) st.message_start_time_ns = st.message_end_time_ns = log_time_ns;
    st.message_start_time_ns = std::min(st.message_start_time_ns, log_time_ns);
    st.message_end_time_ns = std::max(st.message_end_time_ns, log_time_ns);
    ++st.message_count;
    ++st.channel_message_counts[channel_id];
  };
  auto add_schema = [&](Schema s, const std::string& where) {
    const auto it = out.schemas.find(s.id);
    if (strict && it != out.schemas.end() && !(it->second == s))
      fail(where + ": schema " + std::to_string(s.id) + " differs from its earlier Schema record");
    out.schemas[s.id] = std::move(s);
  };
  auto add_channel = [&](Channel c, const std::string& where) {
    const auto it = out.channels.find(c.id);
    if (strict && it != out.channels.end() && !(it->second == c))
      fail(where + ": channel " + std::to_string(c.id) + " differs from its earlier Channel record");
    if (strict && c.schema_id != 0 && out.schemas.count(c.schema_id) == 0)
      fail(where + ": channel " + std::to_string(c.id) + " names schema " + std::to_string(c.schema_id) +
           ", which no earlier Schema record defines");
    out.channels[c.id] = std::move(c);
  };
  // After a chunk's message indexes: if it has any, every channel in it must have one.
  auto end_of_message_indexes = [&]() {
    if (!strict || last_chunk == nullptr || last_chunk->message_index_offsets.empty()) return;
    std::map<uint16_t, uint64_t> channels_in_chunk;
    for (const ChunkMessage& m : chunk_messages) ++channels_in_chunk[m.channel_id];
    for (const auto& [channel_id, count] : channels_in_chunk)
      if (last_chunk->message_index_offsets.count(channel_id) == 0)
        fail("chunk at offset " + std::to_string(last_chunk->chunk_start_offset) + ": no Message Index for its " +
             std::to_string(count) + " messages on channel " + std::to_string(channel_id));
  };

  for (uint64_t pos = data_start; pos < data_limit;) {
    RecordHead head;
    std::string why;
    if (!read_record_head(file, pos, data_limit, head, why))
      fail(why + " in the data section, which ends at offset " + std::to_string(data_limit));
    const RecordPlace place{&path(), head.opcode, head.offset};
    if (head.opcode != kMessageIndex) {
      end_of_message_indexes();
      last_chunk = nullptr;
    }
    switch (head.opcode) {
      case kDataEnd: {
        read_record_content(head, content);
        Decoder d(content.data(), content.size(), place);
        out.has_data_end = true;
        out.data_end_offset = head.offset;
        out.data_end_record_end = head.end();
        out.data_section_crc = d.u32();
        pos = data_limit;  // the data section ends here; verify() checks nothing follows
        continue;
      }
      case kSchema: {
        read_record_content(head, content);
        Decoder d(content.data(), content.size(), place);
        add_schema(decode_schema(d), place.describe());
        break;
      }
      case kChannel: {
        read_record_content(head, content);
        Decoder d(content.data(), content.size(), place);
        add_channel(decode_channel(d), place.describe());
        break;
      }
      case kMessage: {
        read_record_content(head, content);
        Decoder d(content.data(), content.size(), place);
        const MessageRecord m = decode_message(d);
        count_message(m.channel_id, m.log_time_ns, place.describe());
        break;
      }
      case kChunk: {
        read_record_content(head, content);
        Decoder d(content.data(), content.size(), place);
        const ChunkRecord c = decode_chunk(d);
        decompress_chunk(path(), head.offset, c, dctx.get(), records);
        ChunkIndex found;
        found.message_start_time_ns = c.message_start_time_ns;
        found.message_end_time_ns = c.message_end_time_ns;
        found.chunk_start_offset = head.offset;
        found.chunk_length = head.end() - head.offset;
        found.compression = c.compression;
        found.compressed_size = c.records_size;
        found.uncompressed_size = c.uncompressed_size;
        chunk_messages.clear();
        ChunkRecords inner(path(), head.offset, records.data(), records.size());
        for (InnerRecord r; inner.next(r);) {
          Decoder rd(r.content, r.content_size, inner.place(r));
          if (r.opcode == kMessage) {
            const MessageRecord m = decode_message(rd);
            const std::string where = strict ? inner.place(r).describe() : std::string();
            count_message(m.channel_id, m.log_time_ns, where);
            if (strict && (m.log_time_ns < c.message_start_time_ns || m.log_time_ns > c.message_end_time_ns))
              rd.fail("log time " + std::to_string(m.log_time_ns) + " outside the chunk's [" +
                      std::to_string(c.message_start_time_ns) + ", " + std::to_string(c.message_end_time_ns) + "]");
            chunk_messages.push_back({r.offset, m.channel_id, m.log_time_ns});
          } else if (r.opcode == kSchema) {
            add_schema(decode_schema(rd), inner.place(r).describe());
          } else if (r.opcode == kChannel) {
            add_channel(decode_channel(rd), inner.place(r).describe());
          }
        }
        out.chunks.push_back(std::move(found));
        last_chunk = &out.chunks.back();
        ++st.chunk_count;
        break;
      }
      case kMessageIndex: {
        read_record_content(head, content);
        Decoder d(content.data(), content.size(), place);
        const MessageIndexRecord index = decode_message_index(d);
        if (last_chunk == nullptr) {
          if (strict) d.fail("follows no chunk");
          break;
        }
        if (strict) {
          if (last_chunk->message_index_offsets.count(index.channel_id))
            d.fail("a second Message Index for channel " + std::to_string(index.channel_id) + " of the chunk at offset " +
                   std::to_string(last_chunk->chunk_start_offset));
          uint64_t on_channel = 0;
          for (const ChunkMessage& m : chunk_messages) on_channel += m.channel_id == index.channel_id;
          if (on_channel != index.entries.size())
            d.fail("lists " + std::to_string(index.entries.size()) + " messages on channel " +
                   std::to_string(index.channel_id) + ", the chunk at offset " +
                   std::to_string(last_chunk->chunk_start_offset) + " holds " + std::to_string(on_channel));
          for (const auto& [log_time_ns, offset] : index.entries) {
            // chunk_messages is in record order, so sorted by offset.
            const auto it = std::lower_bound(chunk_messages.begin(), chunk_messages.end(), offset,
                                             [](const ChunkMessage& m, uint64_t o) { return m.offset < o; });
            if (it == chunk_messages.end() || it->offset != offset || it->channel_id != index.channel_id ||
                it->log_time_ns != log_time_ns)
              d.fail("entry (log time " + std::to_string(log_time_ns) + ", offset " + std::to_string(offset) +
                     ") is not a message on channel " + std::to_string(index.channel_id) + " in the chunk at offset " +
                     std::to_string(last_chunk->chunk_start_offset));
          }
        }
        last_chunk->message_index_offsets[index.channel_id] = head.offset;
        last_chunk->message_index_length += head.end() - head.offset;
        break;
      }
      case kAttachment:
        ++st.attachment_count;
        break;
      case kMetadata:
        ++st.metadata_count;
        break;
      default:
        break;  // chunk/attachment/metadata indexes, unknown opcodes: skipped
    }
    pos = head.end();
  }
  end_of_message_indexes();
  st.schema_count = static_cast<uint16_t>(out.schemas.size());
  st.channel_count = static_cast<uint32_t>(out.channels.size());
  return out;
}

Reader::Reader(const std::string& path) : state_(std::make_unique<State>(path)) { state_->open(); }

Reader::~Reader() = default;

const std::string& Reader::profile() const { return state_->profile; }
const std::string& Reader::library() const { return state_->library; }
const std::map<uint16_t, Schema>& Reader::schemas() const { return state_->schemas; }
const std::map<uint16_t, Channel>& Reader::channels() const { return state_->channels; }
const Statistics& Reader::statistics() const { return state_->stats; }
const std::vector<ChunkIndex>& Reader::chunk_indexes() const { return state_->chunk_indexes; }

bool Reader::next(MessageView& out) {
  State& s = *state_;
  for (;;) {
    if (s.in_chunk) {
      InnerRecord r;
      bool got;
      try {
        got = s.in_chunk->next(r);
        if (got) {
          Decoder d(r.content, r.content_size, s.in_chunk->place(r));
          if (r.opcode == kMessage) {
            out = decode_message(d);
            return true;
          }
          // Other writers may put schemas and channels inside chunks.
          if (r.opcode == kSchema) {
            Schema schema = decode_schema(d);
            s.schemas.emplace(schema.id, std::move(schema));
          } else if (r.opcode == kChannel) {
            Channel channel = decode_channel(d);
            s.channels.emplace(channel.id, std::move(channel));
          }
          continue;
        }
      } catch (...) {
        s.in_chunk.reset();  // a later call goes on after this chunk
        throw;
      }
      s.in_chunk.reset();
    }
    if (s.at_data_end || s.position >= s.data_limit) {
      s.at_data_end = true;
      return false;
    }
    RecordHead head;
    std::string why;
    if (!read_record_head(s.file, s.position, s.data_limit, head, why)) {
      s.at_data_end = true;
      s.fail(why + " in the data section, which ends at offset " + std::to_string(s.data_limit));
    }
    s.position = head.end();  // past this record even if it turns out corrupt
    const RecordPlace place{&s.path(), head.opcode, head.offset};
    switch (head.opcode) {
      case kDataEnd:
        s.at_data_end = true;
        return false;
      case kChunk: {
        s.read_record_content(head, s.record);
        Decoder d(s.record.data(), s.record.size(), place);
        const ChunkRecord c = decode_chunk(d);
        decompress_chunk(s.path(), head.offset, c, s.dctx.get(), s.chunk);
        s.in_chunk.emplace(s.path(), head.offset, s.chunk.data(), s.chunk.size());
        break;
      }
      case kMessage: {
        s.read_record_content(head, s.record);
        Decoder d(s.record.data(), s.record.size(), place);
        out = decode_message(d);
        return true;
      }
      case kSchema: {
        std::vector<uint8_t> content;
        s.read_record_content(head, content);
        Decoder d(content.data(), content.size(), place);
        Schema schema = decode_schema(d);
        s.schemas.emplace(schema.id, std::move(schema));
        break;
      }
      case kChannel: {
        std::vector<uint8_t> content;
        s.read_record_content(head, content);
        Decoder d(content.data(), content.size(), place);
        Channel channel = decode_channel(d);
        s.channels.emplace(channel.id, std::move(channel));
        break;
      }
      default:
        break;  // message indexes, attachments, metadata, unknown opcodes
    }
  }
}

void Reader::rewind() {
  State& s = *state_;
  s.position = s.data_start;
  s.at_data_end = false;
  s.in_chunk.reset();
}

void Reader::verify() {
  State& s = *state_;
  const std::string verify = "verify: ";
  const DataSection found = s.scan_data_section(true);

  // Data End and the data section CRC.
  if (!found.has_data_end)
    s.fail(verify + "the data section (offsets " + std::to_string(s.data_start) + " to " + std::to_string(s.data_limit) +
           ") has no Data End record");
  if (found.data_end_record_end != s.data_limit)
    s.fail(verify + std::to_string(s.data_limit - found.data_end_record_end) +
           " bytes between the Data End record at offset " + std::to_string(found.data_end_offset) +
           " and the end of the data section at offset " + std::to_string(s.data_limit));
  if (found.data_section_crc != 0) {
    const uint32_t computed = s.file.crc_of_range(0, found.data_end_offset);
    if (computed != found.data_section_crc)
      s.fail("data section CRC mismatch: the Data End record at offset " + std::to_string(found.data_end_offset) +
             " says " + hex32(found.data_section_crc) + ", bytes 0 to " + std::to_string(found.data_end_offset) +
             " compute " + hex32(computed));
  }
  if (s.footer.summary_start == 0) return;  // nothing more to check against

  // Summary CRC (the constructor checked it too; the file may have changed since).
  if (s.footer.summary_crc != 0) {
    const uint32_t computed =
        s.file.crc_of_range(s.footer.summary_start, s.footer_offset + kRecordPrefixBytes + 16);
    if (computed != s.footer.summary_crc)
      s.fail("summary CRC mismatch: the Footer at offset " + std::to_string(s.footer_offset) + " says " +
             hex32(s.footer.summary_crc) + ", bytes " + std::to_string(s.footer.summary_start) + " to " +
             std::to_string(s.footer_offset + kRecordPrefixBytes + 16) + " compute " + hex32(computed));
  }

  // Summary offsets: each names a run of whole records of its group's opcode.
  for (const SummaryOffset& g : s.summary_offsets) {
    const std::string what = verify + "Summary Offset for " + opcode_name(g.group_opcode) + " records at offset " +
                             std::to_string(g.group_start) + " (length " + std::to_string(g.group_length) + ")";
    const uint64_t group_end = g.group_start + g.group_length;
    auto first = std::find_if(s.summary_records.begin(), s.summary_records.end(),
                              [&](const RecordHead& r) { return r.offset == g.group_start; });
    if (first == s.summary_records.end() || group_end < g.group_start || group_end > s.footer_offset)
      s.fail(what + ": no summary record starts there");
    uint64_t covered = g.group_start;
    for (auto it = first; it != s.summary_records.end() && it->offset < group_end; ++it) {
      if (it->opcode != g.group_opcode) s.fail(what + ": holds a " + opcode_name(it->opcode) + " record at offset " + std::to_string(it->offset));
      covered = it->end();
    }
    if (covered != group_end) s.fail(what + ": does not end at a record boundary");
  }
  if (s.footer.summary_offset_start != 0) {
    for (const RecordHead& r : s.summary_records)
      if (r.offset >= s.footer.summary_offset_start && r.opcode != kSummaryOffset)
        s.fail(verify + "the summary offset section (from offset " + std::to_string(s.footer.summary_offset_start) +
               ") holds a " + opcode_name(r.opcode) + " record at offset " + std::to_string(r.offset));
  }

  // The summary's schemas and channels are those of the data section.
  if (s.summary_has_schemas) {
    for (const auto& [id, schema] : found.schemas)
      if (s.schemas.count(id) == 0 || !(s.schemas.at(id) == schema))
        s.fail(verify + "schema " + std::to_string(id) + " of the data section is " +
               (s.schemas.count(id) ? "different in" : "missing from") + " the summary");
    for (const auto& [id, schema] : s.schemas)
      if (found.schemas.count(id) == 0) s.fail(verify + "summary schema " + std::to_string(id) + " is not in the data section");
  }
  if (s.summary_has_channels) {
    for (const auto& [id, channel] : found.channels)
      if (s.channels.count(id) == 0 || !(s.channels.at(id) == channel))
        s.fail(verify + "channel " + std::to_string(id) + " of the data section is " +
               (s.channels.count(id) ? "different in" : "missing from") + " the summary");
    for (const auto& [id, channel] : s.channels)
      if (found.channels.count(id) == 0) s.fail(verify + "summary channel " + std::to_string(id) + " is not in the data section");
  }

  // Chunk indexes, where the summary has them, one per chunk and pointing at it.
  if (!s.chunk_indexes.empty()) {
    if (s.chunk_indexes.size() != found.chunks.size())
      s.fail(verify + "the summary has " + std::to_string(s.chunk_indexes.size()) + " Chunk Index records, the data section " +
             std::to_string(found.chunks.size()) + " chunks");
    for (size_t i = 0; i < found.chunks.size(); ++i) {
      const ChunkIndex& want = found.chunks[i];
      const ChunkIndex& got = s.chunk_indexes[i];
      const std::string what = verify + "Chunk Index " + std::to_string(i) + " (chunk_start_offset " +
                               std::to_string(got.chunk_start_offset) + ")";
      auto check = [&](bool ok, const char* field, uint64_t index_value, uint64_t chunk_value) {
        if (!ok)
          s.fail(what + ": " + field + " " + std::to_string(index_value) + ", the chunk at offset " +
                 std::to_string(want.chunk_start_offset) + " has " + std::to_string(chunk_value));
      };
      check(got.chunk_start_offset == want.chunk_start_offset, "chunk_start_offset", got.chunk_start_offset, want.chunk_start_offset);
      check(got.chunk_length == want.chunk_length, "chunk_length", got.chunk_length, want.chunk_length);
      check(got.message_start_time_ns == want.message_start_time_ns, "message_start_time", got.message_start_time_ns, want.message_start_time_ns);
      check(got.message_end_time_ns == want.message_end_time_ns, "message_end_time", got.message_end_time_ns, want.message_end_time_ns);
      check(got.compressed_size == want.compressed_size, "compressed_size", got.compressed_size, want.compressed_size);
      check(got.uncompressed_size == want.uncompressed_size, "uncompressed_size", got.uncompressed_size, want.uncompressed_size);
      check(got.message_index_length == want.message_index_length, "message_index_length", got.message_index_length, want.message_index_length);
      if (got.compression != want.compression)
        s.fail(what + ": compression \"" + got.compression + "\", the chunk's is \"" + want.compression + "\"");
      if (got.message_index_offsets != want.message_index_offsets)
        s.fail(what + ": message_index_offsets do not point at the Message Index records after the chunk");
    }
  }

  // Statistics against the counts of the data section.
  if (s.summary_has_statistics) {
    const Statistics& a = s.stats;
    const Statistics& b = found.stats;
    const std::string what = verify + "Statistics at offset " + std::to_string(s.statistics_offset) + ": ";
    auto check = [&](const char* field, uint64_t stated, uint64_t counted) {
      if (stated != counted)
        s.fail(what + field + " " + std::to_string(stated) + ", the data section holds " + std::to_string(counted));
    };
    check("message_count", a.message_count, b.message_count);
    check("schema_count", a.schema_count, b.schema_count);
    check("channel_count", a.channel_count, b.channel_count);
    check("attachment_count", a.attachment_count, b.attachment_count);
    check("metadata_count", a.metadata_count, b.metadata_count);
    check("chunk_count", a.chunk_count, b.chunk_count);
    check("message_start_time", a.message_start_time_ns, b.message_start_time_ns);
    check("message_end_time", a.message_end_time_ns, b.message_end_time_ns);
    for (const auto& [channel_id, count] : b.channel_message_counts) {
      const auto it = a.channel_message_counts.find(channel_id);
      check(("channel_message_counts[" + std::to_string(channel_id) + "]").c_str(),
            it == a.channel_message_counts.end() ? 0 : it->second, count);
    }
    for (const auto& [channel_id, count] : a.channel_message_counts)
      if (b.channel_message_counts.count(channel_id) == 0)
        check(("channel_message_counts[" + std::to_string(channel_id) + "]").c_str(), count, 0);
  }
}

}  // namespace ttvla::mcap
