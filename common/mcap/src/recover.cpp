// mcap::recover: salvages the complete, CRC-clean part of a file with no usable summary (a recorder
// killed mid-run, a disk filled up) by scanning its data section from the start.
#include <algorithm>
#include <filesystem>
#include <set>

#include "records.h"

namespace ttvla::mcap {

using namespace detail;

namespace {

// What a chunk holds, checked in full before any of it is written.
struct ChunkContents {
  std::vector<Schema> schemas;
  std::vector<Channel> channels;
  std::vector<MessageRecord> messages;  // pointing into the decompressed records
};

// Why a record cannot be kept; carries the stop reason.
struct Unusable {
  std::string reason;
};

class Recovery {
 public:
  Recovery(const InputFile& in, Writer& out) : in_(in), out_(out), dctx_(ZSTD_createDCtx()) {
    if (!dctx_) throw McapError("mcap " + in.path() + ": cannot create a zstd context");
  }

  // Scans from `data_start` to the end of the file, writing what is usable.
  RecoverReport run(uint64_t data_start) {
    RecoverReport report;
    const uint64_t size = in_.size();
    uint64_t pos = data_start;
    try {
      while (true) {
        if (pos == size) {
          report.stop_reason = "end of file at offset " + std::to_string(pos) + " (no Data End record)";
          break;
        }
        RecordHead head;
        std::string why;
        if (!read_record_head(in_, pos, size, head, why)) throw Unusable{why};
        if (head.opcode == kDataEnd) {
          report.stop_reason = "end of data section";
          pos = size;
          break;
        }
        if (head.opcode == kFooter) throw Unusable{"Footer at offset " + std::to_string(pos) + " without a Data End record"};
        take(head, report);
        pos = head.end();
      }
    } catch (const Unusable& u) {
      report.stop_reason = u.reason;
    }
    report.bytes_dropped = size - pos;
    return report;
  }

 private:
  void take(const RecordHead& head, RecoverReport& report) {
    const RecordPlace place{&in_.path(), head.opcode, head.offset};
    switch (head.opcode) {
      case kSchema:
      case kChannel:
      case kMessage:
      case kChunk:
        break;
      default:
        return;  // indexes are rebuilt; attachments, metadata and unknown records are not copied
    }
    in_.read_at(head.content_offset(), content_, static_cast<size_t>(head.content_length));
    try {
      Decoder d(content_.data(), content_.size(), place);
      if (head.opcode == kSchema) {
        add_schema(decode_schema(d), place);
      } else if (head.opcode == kChannel) {
        add_channel(decode_channel(d), place);
      } else if (head.opcode == kMessage) {
        const MessageRecord m = decode_message(d);
        check_channel(m.channel_id, {}, place);
        write(m);
        ++report.messages_recovered;
      } else {
        take_chunk(head, d, report);
      }
    } catch (const FormatError& e) {
      throw Unusable{e.detail()};
    }
  }

  void take_chunk(const RecordHead& head, Decoder& d, RecoverReport& report) {
    const ChunkRecord c = decode_chunk(d);
    decompress_chunk(in_.path(), head.offset, c, dctx_.get(), records_);
    ChunkContents contents;
    std::map<uint16_t, uint16_t> new_channels;  // channel -> schema, defined inside this chunk
    ChunkRecords inner(in_.path(), head.offset, records_.data(), records_.size());
    for (InnerRecord r; inner.next(r);) {
      Decoder rd(r.content, r.content_size, inner.place(r));
      if (r.opcode == kMessage) {
        contents.messages.push_back(decode_message(rd));
        check_channel(contents.messages.back().channel_id, new_channels, inner.place(r));
      } else if (r.opcode == kSchema) {
        contents.schemas.push_back(decode_schema(rd));
      } else if (r.opcode == kChannel) {
        contents.channels.push_back(decode_channel(rd));
        new_channels[contents.channels.back().id] = contents.channels.back().schema_id;
      }
    }
    const RecordPlace place{&in_.path(), head.opcode, head.offset};
    for (const Channel& ch : contents.channels) {
      const bool schema_known = ch.schema_id == 0 || schemas_.count(ch.schema_id) ||
                                std::any_of(contents.schemas.begin(), contents.schemas.end(),
                                            [&](const Schema& s) { return s.id == ch.schema_id; });
      if (!schema_known)
        throw Unusable{place.describe() + ": channel " + std::to_string(ch.id) + " names schema " +
                       std::to_string(ch.schema_id) + ", which no earlier Schema record defines"};
    }
    // All of it checks: now write it, as one output chunk (unless chunk_size_bytes splits it).
    for (Schema& s : contents.schemas) add_schema(std::move(s), place);
    for (Channel& ch : contents.channels) add_channel(std::move(ch), place);
    for (const MessageRecord& m : contents.messages) write(m);
    out_.flush();
    ++report.chunks_recovered;
    report.messages_recovered += contents.messages.size();
  }

  void add_schema(const Schema& s, const RecordPlace& place) {
    try {
      out_.add_schema(s);
    } catch (const std::invalid_argument&) {
      throw Unusable{place.describe() + ": schema " + std::to_string(s.id) + " differs from its earlier Schema record"};
    }
    schemas_.insert(s.id);
  }

  void add_channel(const Channel& c, const RecordPlace& place) {
    try {
      out_.add_channel(c);
    } catch (const std::invalid_argument&) {
      throw Unusable{place.describe() + ": channel " + std::to_string(c.id) +
                     " differs from its earlier Channel record or names an undefined schema " +
                     std::to_string(c.schema_id)};
    }
    channels_.insert(c.id);
  }

  void check_channel(uint16_t channel_id, const std::map<uint16_t, uint16_t>& defined_in_chunk,
                     const RecordPlace& place) const {
    if (channels_.count(channel_id) == 0 && defined_in_chunk.count(channel_id) == 0)
      throw Unusable{place.describe() + ": message on channel " + std::to_string(channel_id) +
                     ", which no earlier Channel record defines"};
  }

  void write(const MessageRecord& m) {
    out_.write(m.channel_id, m.sequence, m.log_time_ns, m.publish_time_ns, m.data, m.size);
  }

  const InputFile& in_;
  Writer& out_;
  ZstdDctx dctx_;
  std::set<uint16_t> schemas_, channels_;  // ids written to the output
  std::vector<uint8_t> content_, records_;
};

}  // namespace

RecoverReport recover(const std::string& in, const std::string& out, WriterOptions options) {
  std::error_code ec;
  if (std::filesystem::exists(out, ec) && std::filesystem::equivalent(in, out, ec))
    throw std::invalid_argument("mcap recover: the output " + out + " is the input file");
  const InputFile input(in);
  std::string profile, library;
  const uint64_t data_start = read_magic_and_header(input, profile, library);
  if (options.profile.empty()) options.profile = profile;
  Writer writer(out, options);
  Recovery recovery(input, writer);
  const RecoverReport report = recovery.run(data_start);
  writer.close();
  return report;
}

}  // namespace ttvla::mcap
