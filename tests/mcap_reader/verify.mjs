// Independent check of a ttvla MCAP recording with the reference TypeScript MCAP library
// (@mcap/core) and Foxglove's OMG IDL CDR decoder: nothing of ttvla's own reader is used.
//
//   node verify.mjs FILE.mcap
//
// Prints one JSON object on stdout and exits 0 when every check passes, 1 otherwise:
//   { ok, errors: [...], library, profile, message_count, chunk_count,
//     channels: { TOPIC: { id, schema, schema_encoding, message_encoding, metadata, count,
//                          first: {decoded fields}, last: {decoded fields} } } }
// Checks: the stream reader parses the whole file with CRC validation (chunks, data section);
// the data-section and summary CRCs recomputed here; the indexed reader reads every message
// through the chunk indexes with CRC validation; both readers and the summary statistics agree
// on the counts per channel; every message of every omgidl/cdr channel decodes with its schema.
import { readFileSync } from "node:fs";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import { parseIDL } from "@foxglove/omgidl-parser";
import { MessageReader } from "@foxglove/omgidl-serialization";
import { crc32 } from "@foxglove/crc";

const path = process.argv[2];
if (!path) {
  console.error("usage: node verify.mjs FILE.mcap");
  process.exit(2);
}

const errors = [];
const fail = (what) => errors.push(what);

// JSON-friendly: bigints as strings, byte arrays and long numeric arrays summarised.
function summarise(value) {
  if (typeof value === "bigint") return value.toString();
  if (ArrayBuffer.isView(value)) return value.length > 16 ? { length: value.length } : Array.from(value, summarise);
  if (Array.isArray(value)) return value.length > 16 && typeof value[0] === "number" ? { length: value.length } : value.map(summarise);
  if (value && typeof value === "object") {
    const out = {};
    for (const [k, v] of Object.entries(value)) out[k] = summarise(v);
    return out;
  }
  return value;
}

const file = new Uint8Array(readFileSync(path));
const decompressHandlers = await loadDecompressHandlers();
const view = new DataView(file.buffer, file.byteOffset, file.byteLength);

// 1. Stream reader over every record, CRCs validated.
const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true, includeChunks: true });
const streamCounts = new Map();
let header, footer, dataEnd, statistics;
let chunks = 0;
try {
  stream.append(file);
  for (let record; (record = stream.nextRecord()); ) {
    switch (record.type) {
      case "Header": header = record; break;
      case "Footer": footer = record; break;
      case "DataEnd": dataEnd = record; break;
      case "Statistics": statistics = record; break;
      case "Chunk": chunks++; break;
      case "Message": streamCounts.set(record.channelId, (streamCounts.get(record.channelId) ?? 0) + 1); break;
      default: break;
    }
  }
  if (!stream.done()) fail(`stream reader: file not complete (${stream.bytesRemaining()} bytes left unparsed)`);
} catch (e) {
  fail(`stream reader: ${e.message}`);
}

// 2. The two file-level CRCs, recomputed here.
if (footer && dataEnd) {
  const footerStart = file.length - 8 /* magic */ - (1 + 8 + 8 + 8 + 4);
  // The Data End record (opcode, length, crc) sits right before the summary (or the footer).
  const summaryStart = Number(footer.summaryStart);
  const dataEndStart = (summaryStart > 0 ? summaryStart : footerStart) - (1 + 8 + 4);
  if (file[dataEndStart] !== 0x0f) fail(`no Data End record at offset ${dataEndStart}`);
  const dataCrc = crc32(file.subarray(0, dataEndStart));
  if (dataEnd.dataSectionCrc !== 0 && dataEnd.dataSectionCrc !== dataCrc)
    fail(`data section CRC: file says ${dataEnd.dataSectionCrc}, bytes give ${dataCrc}`);
  if (dataEnd.dataSectionCrc === 0) fail("data section CRC not written (0)");
  if (summaryStart > 0) {
    const summaryCrc = crc32(file.subarray(summaryStart, footerStart + 1 + 8 + 8 + 8));
    if (footer.summaryCrc !== summaryCrc) fail(`summary CRC: footer says ${footer.summaryCrc}, bytes give ${summaryCrc}`);
  } else {
    fail("no summary section");
  }
  if (view.getUint8(footerStart) !== 0x02) fail(`no Footer record at offset ${footerStart}`);
} else {
  fail("no Footer or Data End record");
}

// 3. Indexed reader: every message through the chunk indexes, CRCs validated.
const readable = {
  size: async () => BigInt(file.length),
  read: async (offset, length) => file.subarray(Number(offset), Number(offset + length)),
};
const result = { ok: false, errors, channels: {} };
try {
  const indexed = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  result.library = indexed.header.library;
  result.profile = indexed.header.profile;
  result.chunk_count = indexed.chunkIndexes.length;
  if (chunks !== indexed.chunkIndexes.length) fail(`${chunks} chunks in the data section, ${indexed.chunkIndexes.length} chunk indexes`);
  const stats = indexed.statistics;
  if (!stats) fail("no Statistics record");
  result.message_count = stats ? Number(stats.messageCount) : 0;

  const decoders = new Map();
  for (const [id, channel] of indexed.channelsById) {
    const schema = indexed.schemasById.get(channel.schemaId);
    const entry = {
      id,
      schema: schema?.name ?? null,
      schema_encoding: schema?.encoding ?? null,
      message_encoding: channel.messageEncoding,
      metadata: Object.fromEntries(channel.metadata),
      count: 0,
    };
    result.channels[channel.topic] = entry;
    if (schema && schema.encoding === "omgidl" && channel.messageEncoding === "cdr") {
      try {
        const definitions = parseIDL(new TextDecoder().decode(schema.data));
        decoders.set(id, new MessageReader(schema.name, definitions));
      } catch (e) {
        fail(`schema ${schema.name} of ${channel.topic} does not parse: ${e.message}`);
      }
    } else {
      fail(`channel ${channel.topic}: not omgidl/cdr (${schema?.encoding}/${channel.messageEncoding})`);
    }
  }
  const topicOf = (id) => indexed.channelsById.get(id)?.topic;
  let previousLogTime = -1n;
  for await (const message of indexed.readMessages({ validateCrcs: true })) {
    const entry = result.channels[topicOf(message.channelId)];
    entry.count++;
    if (message.logTime < previousLogTime) fail(`messages out of log-time order at ${message.logTime}`);
    previousLogTime = message.logTime;
    const decoder = decoders.get(message.channelId);
    if (!decoder) continue;
    try {
      const decoded = decoder.readMessage(message.data);
      if (entry.count === 1) entry.first = summarise(decoded);
      entry.last = summarise(decoded);
    } catch (e) {
      if (!entry.decode_error) fail(`${topicOf(message.channelId)} message ${entry.count} does not decode: ${e.message}`);
      entry.decode_error = e.message;
    }
  }
  for (const [id, channel] of indexed.channelsById) {
    const entry = result.channels[channel.topic];
    const streamed = streamCounts.get(id) ?? 0;
    const counted = stats ? Number(stats.channelMessageCounts.get(id) ?? 0n) : -1;
    if (entry.count !== streamed || entry.count !== counted)
      fail(`${channel.topic}: ${entry.count} indexed, ${streamed} streamed, ${counted} in the statistics`);
  }
} catch (e) {
  fail(`indexed reader: ${e.message}`);
}

result.ok = errors.length === 0;
console.log(JSON.stringify(result, null, 1));
process.exit(result.ok ? 0 : 1);
