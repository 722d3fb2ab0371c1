#!/usr/bin/env node
// Independent reader for the project's MCAP recordings: not the project's code, not the Python
// `mcap` package it writes with, but Foxglove's TypeScript `@mcap/core`, with every CRC checked,
// and ajv (JSON Schema draft 2020-12) validating every JSON message against its channel's schema.
//
// Usage: node check.mjs FILE.mcap [--allow-truncated]
//
// Passes over the file:
// 1. a walk over the top-level records (opcode + length only) that finds the DataEnd record and
//    checks the data-section CRC (every byte before DataEnd);
// 2. McapStreamReader over the whole file (validateCrcs: chunk CRCs, attachment CRCs), which
//    yields every message: each JSON message is parsed and validated;
// 3. when the file has a footer: McapIndexedReader (summary CRC checked on open, chunk CRCs
//    through readMessages({validateCrcs: true}), attachment CRCs through readAttachments), whose
//    per-channel message counts must equal the stream pass's and the Statistics record's.
//
// Prints one JSON line on stdout:
//   ok             no error and no invalid message (a truncated file is an error unless
//                  --allow-truncated; then the truncation is under "warnings")
//   file, bytes    the path given, its size
//   messages       messages read by the stream reader; channels: {topic: count}
//   schemas        [{id, name, encoding}] in file order
//   invalid        the first 20 messages that are not JSON or break their schema:
//                  [{topic, error, log_time (ns, a string), sequence}]; invalid_count: all of them
//   skipped        channels not validated (message encoding not "json" or schema encoding not
//                  "jsonschema"): [{topic, message_encoding, schema_encoding, messages}]
//   crc_checked    some CRC was present and checked; crc: {chunks (chunks whose CRC the stream
//                  reader checked), chunks_total, attachments, data_section and summary (true:
//                  checked and right, false: wrong, "absent": the writer left it 0 / no footer)}
//   truncated      the file ends before its footer and closing magic
//   indexed        null without a footer, else {messages, channels, chunk_indexes,
//                  chunk_indexes_crc, statistics_messages} from McapIndexedReader
//   errors         [...] CRC mismatches, decompression failures, count mismatches, truncation
// Exits 0 if ok, 1 if not, 2 on bad usage. A file shorter than the magic is never ok.

import { open } from "node:fs/promises";
import { createReadStream } from "node:fs";

import { crc32Final, crc32Init, crc32Update } from "@foxglove/crc";
import { McapIndexedReader, McapStreamReader, MCAP_MAGIC } from "@mcap/core";
import Ajv2020 from "ajv/dist/2020.js";
import lz4 from "@foxglove/wasm-lz4";
import * as zstd from "@foxglove/wasm-zstd";

const MAX_INVALID = 20;
const OP_DATA_END = 0x0f;
const OP_FOOTER = 0x02;
const RECORD_PREFIX = 9; // opcode (1) + content length (8)

function usage(message) {
  process.stderr.write(`${message}\nusage: node check.mjs FILE.mcap [--allow-truncated]\n`);
  process.exit(2);
}

function parseArgs(argv) {
  let file;
  let allowTruncated = false;
  for (const arg of argv) {
    if (arg === "--allow-truncated") allowTruncated = true;
    else if (arg === "-h" || arg === "--help") usage("Checks an MCAP file independently.");
    else if (arg.startsWith("--")) usage(`unknown option ${arg}`);
    else if (file === undefined) file = arg;
    else usage(`unexpected argument ${arg}`);
  }
  if (file === undefined) usage("no file given");
  return { file, allowTruncated };
}

function message(err) {
  return err instanceof Error ? err.message : String(err);
}

async function decompressHandlers() {
  await Promise.all([zstd.isLoaded, lz4.isLoaded]);
  const guarded = (name, fn) => (buffer, size) => {
    try {
      return fn(buffer, Number(size));
    } catch (err) {
      throw new Error(
        `${name} chunk does not decompress (${buffer.byteLength} bytes to ${size}): ${message(err)}`,
      );
    }
  };
  return {
    zstd: guarded("zstd", (buffer, size) => zstd.decompress(buffer, size)),
    lz4: guarded("lz4", (buffer, size) => lz4(buffer, size)),
  };
}

/** IReadable over an open file handle, for McapIndexedReader. */
function fileReadable(handle, size) {
  return {
    size: async () => BigInt(size),
    read: async (offset, length) => {
      const start = Number(offset);
      const n = Number(length);
      if (start < 0 || n < 0 || start + n > size) {
        throw new Error(`read of ${n} bytes at ${start} is beyond the end of the file (${size})`);
      }
      const buf = new Uint8Array(n);
      let done = 0;
      while (done < n) {
        const { bytesRead } = await handle.read(buf, done, n - done, start + done);
        if (bytesRead === 0) throw new Error(`unexpected end of file at ${start + done}`);
        done += bytesRead;
      }
      return buf;
    },
  };
}

async function readAt(handle, offset, n) {
  const buf = Buffer.alloc(n);
  const { bytesRead } = await handle.read(buf, 0, n, offset);
  return buf.subarray(0, bytesRead);
}

/** Top-level record walk: where DataEnd is and the data-section CRC it stores. */
async function findDataEnd(handle, size) {
  let offset = MCAP_MAGIC.length;
  while (offset + RECORD_PREFIX <= size) {
    const prefix = await readAt(handle, offset, RECORD_PREFIX);
    const opcode = prefix[0];
    const length = prefix.readBigUInt64LE(1);
    const end = BigInt(offset + RECORD_PREFIX) + length;
    if (opcode === OP_DATA_END) {
      if (length < 4n || end > BigInt(size)) return { offset, incomplete: true };
      const crc = (await readAt(handle, offset + RECORD_PREFIX, 4)).readUInt32LE(0);
      return { offset, crc };
    }
    if (opcode === OP_FOOTER) return { offset: undefined, footerAt: offset };
    if (end > BigInt(size)) return { offset: undefined, incompleteAt: offset };
    offset = Number(end);
  }
  return { offset: undefined, incompleteAt: offset < size ? offset : undefined };
}

class Validator {
  constructor(result) {
    this.result = result;
    this.ajv = new Ajv2020({ allErrors: false, strict: true, strictTuples: false });
    this.bySchema = new Map(); // schema id -> compiled validate function
    this.byChannel = new Map(); // channel id -> validate function, or null when not validated
    this.decoder = new TextDecoder("utf-8", { fatal: true });
    this.skipped = new Map(); // topic -> {topic, message_encoding, schema_encoding, messages}
  }

  compile(schema) {
    let validate = this.bySchema.get(schema.id);
    if (validate === undefined) {
      try {
        validate = this.ajv.compile(JSON.parse(this.decoder.decode(schema.data)));
      } catch (err) {
        this.result.errors.push(`schema ${schema.id} (${schema.name}) does not compile: ${message(err)}`);
        validate = () => true; // reported once above; do not flag every message as well
      }
      this.bySchema.set(schema.id, validate);
    }
    return validate;
  }

  schemaFor(channel, schemasById) {
    if (this.byChannel.has(channel.id)) return this.byChannel.get(channel.id);
    let validate = null;
    const schema = channel.schemaId === 0 ? undefined : schemasById.get(channel.schemaId);
    if (channel.schemaId !== 0 && !schema) {
      this.result.errors.push(
        `channel ${channel.id} (${channel.topic}) names schema ${channel.schemaId}, which is not in the file`,
      );
    } else if (channel.messageEncoding === "json" && schema?.encoding === "jsonschema") {
      validate = this.compile(schema);
    }
    if (validate === null) {
      this.skipped.set(channel.topic, {
        topic: channel.topic,
        message_encoding: channel.messageEncoding,
        schema_encoding: schema?.encoding ?? "",
        messages: 0,
      });
    }
    this.byChannel.set(channel.id, validate);
    return validate;
  }

  check(channel, msg, schemasById) {
    const validate = this.schemaFor(channel, schemasById);
    if (validate === null) {
      this.skipped.get(channel.topic).messages += 1;
      return;
    }
    let error;
    try {
      const obj = JSON.parse(this.decoder.decode(msg.data));
      if (!validate(obj)) error = this.ajv.errorsText(validate.errors);
    } catch (err) {
      error = `not UTF-8 JSON: ${message(err)}`;
    }
    if (error !== undefined) {
      this.result.invalid_count += 1;
      if (this.result.invalid.length < MAX_INVALID) {
        this.result.invalid.push({
          topic: channel.topic, error, log_time: msg.logTime.toString(), sequence: msg.sequence,
        });
      }
    }
  }
}

async function streamPass(file, dataEnd, handlers, result, validator) {
  const reader = new McapStreamReader({ decompressHandlers: handlers, validateCrcs: true, includeChunks: true });
  const channels = new Map();
  const schemas = new Map();
  let crc = crc32Init();
  let position = 0;
  const stats = { chunks: 0, chunksCrc: 0, attachments: 0, dataEnd: false, complete: false };
  // The data-section CRC covers every byte, so it is computed to the end even after the
  // stream reader failed.
  for await (const piece of createReadStream(file, { highWaterMark: 1 << 20 })) {
    if (dataEnd.offset !== undefined && position < dataEnd.offset) {
      crc = crc32Update(crc, piece.subarray(0, Math.min(piece.length, dataEnd.offset - position)));
    }
    position += piece.length;
    if (stats.failed) continue;
    try {
      if (reader.done()) {
        throw new Error(`${piece.length} bytes after the end of the file's closing magic`);
      }
      reader.append(piece);
      for (let record; (record = reader.nextRecord()); ) {
        switch (record.type) {
          case "Schema":
            schemas.set(record.id, record);
            break;
          case "Channel":
            channels.set(record.id, record);
            break;
          case "Chunk":
            stats.chunks += 1;
            if (record.uncompressedCrc !== 0) stats.chunksCrc += 1;
            break;
          case "Attachment":
            stats.attachments += 1;
            break;
          case "DataEnd":
            stats.dataEnd = true;
            break;
          case "Message": {
            const channel = channels.get(record.channelId);
            result.messages += 1;
            result.channels[channel.topic] = (result.channels[channel.topic] ?? 0) + 1;
            validator.check(channel, record, schemas);
            break;
          }
          default:
            break;
        }
      }
    } catch (err) {
      stats.failed = true;
      result.errors.push(`stream reader: ${message(err)}`);
    }
  }
  if (!stats.failed) {
    stats.complete = reader.done();
    if (!stats.complete && reader.bytesRemaining() > 0) stats.pending = reader.bytesRemaining();
  }
  result.crc.chunks = stats.chunksCrc;
  result.crc.chunks_total = stats.chunks;
  result.crc.attachments = stats.attachments;
  if (dataEnd.offset !== undefined && dataEnd.crc !== undefined && position >= dataEnd.offset) {
    const actual = crc32Final(crc);
    if (dataEnd.crc === 0) {
      result.crc.data_section = "absent";
    } else if (actual !== dataEnd.crc) {
      result.crc.data_section = false;
      result.errors.push(`Incorrect data section CRC ${actual} (expected ${dataEnd.crc})`);
    } else {
      result.crc.data_section = true;
    }
  }
  for (const schema of schemas.values()) {
    result.schemas.push({ id: schema.id, name: schema.name, encoding: schema.encoding });
  }
  return stats;
}

async function indexedPass(handle, size, handlers, result) {
  const indexed = { messages: 0, channels: {} };
  result.indexed = indexed;
  let reader;
  try {
    reader = await McapIndexedReader.Initialize({
      readable: fileReadable(handle, size), decompressHandlers: handlers,
    });
  } catch (err) {
    result.errors.push(`indexed reader: ${message(err)}`);
    return;
  }
  result.crc.summary = reader.footer.summaryCrc !== 0 ? true : "absent";
  try {
    for await (const msg of reader.readMessages({ validateCrcs: true })) {
      const topic = reader.channelsById.get(msg.channelId).topic;
      indexed.messages += 1;
      indexed.channels[topic] = (indexed.channels[topic] ?? 0) + 1;
    }
    for await (const _ of reader.readAttachments({ validateCrcs: true })) {
      // CRC checked by the reader
    }
    indexed.chunk_indexes = reader.chunkIndexes.length;
    indexed.chunk_indexes_crc = reader.chunkIndexes.filter((c) => c.uncompressedCrc !== 0).length;
  } catch (err) {
    result.errors.push(`indexed reader: ${message(err)}`);
    return;
  }
  const stats = reader.statistics;
  if (stats) {
    indexed.statistics_messages = Number(stats.messageCount);
    if (stats.messageCount !== BigInt(result.messages)) {
      result.errors.push(
        `Statistics record says ${stats.messageCount} messages, the stream reader read ${result.messages}`,
      );
    }
    for (const [id, count] of stats.channelMessageCounts) {
      const topic = reader.channelsById.get(id)?.topic ?? `#${id}`;
      if (Number(count) !== (result.channels[topic] ?? 0)) {
        result.errors.push(`Statistics: ${count} messages on ${topic}, read ${result.channels[topic] ?? 0}`);
      }
    }
  }
  if (indexed.messages !== result.messages) {
    result.errors.push(
      `indexed reader read ${indexed.messages} messages, the stream reader ${result.messages}`,
    );
  }
  for (const topic of new Set([...Object.keys(indexed.channels), ...Object.keys(result.channels)])) {
    if ((indexed.channels[topic] ?? 0) !== (result.channels[topic] ?? 0)) {
      result.errors.push(
        `${topic}: ${indexed.channels[topic] ?? 0} messages through the index, ${result.channels[topic] ?? 0} in the stream`,
      );
    }
  }
}

async function check(file, allowTruncated) {
  const result = {
    ok: false, file, messages: 0, channels: {}, schemas: [], invalid: [], invalid_count: 0,
    skipped: [], crc_checked: false, crc: { chunks: 0, data_section: "absent", summary: "absent" },
    truncated: false, indexed: null, errors: [],
  };
  let handle;
  try {
    handle = await open(file, "r");
  } catch (err) {
    result.errors.push(message(err));
    return result;
  }
  try {
    const { size } = await handle.stat();
    result.bytes = size;
    const head = await readAt(handle, 0, MCAP_MAGIC.length);
    if (head.length < MCAP_MAGIC.length || !MCAP_MAGIC.every((b, i) => head[i] === b)) {
      if (MCAP_MAGIC.slice(0, head.length).every((b, i) => head[i] === b)) {
        result.truncated = true;
        result.errors.push(`file is truncated: ${size} bytes, not even the magic`);
      } else {
        result.errors.push("not an MCAP file: bad magic");
      }
      return result;
    }
    const tail = size >= 2 * MCAP_MAGIC.length ? await readAt(handle, size - MCAP_MAGIC.length, MCAP_MAGIC.length) : [];
    const hasFooter = tail.length === MCAP_MAGIC.length && MCAP_MAGIC.every((b, i) => tail[i] === b);

    const handlers = await decompressHandlers();
    const validator = new Validator(result);
    const dataEnd = await findDataEnd(handle, size);
    const stream = await streamPass(file, dataEnd, handlers, result, validator);
    // Without a footer, or ending inside the data with no error: the writer did not finish.
    result.truncated = !hasFooter || (!stream.failed && !stream.complete);
    if (result.truncated) {
      const where = stream.pending ? `, ${stream.pending} bytes of an incomplete record at the end` : "";
      const text = `file is truncated: no footer${where}`;
      if (!allowTruncated) result.errors.push(text);
      else result.warnings = [text];
    }
    if (hasFooter) await indexedPass(handle, size, handlers, result);
    result.skipped = [...validator.skipped.values()];
  } finally {
    await handle.close();
  }
  const crc = result.crc;
  result.crc_checked = crc.chunks > 0 || crc.data_section === true || crc.summary === true;
  result.ok = result.errors.length === 0 && result.invalid_count === 0;
  return result;
}

const { file, allowTruncated } = parseArgs(process.argv.slice(2));
let result;
try {
  result = await check(file, allowTruncated);
} catch (err) {
  result = { ok: false, file, errors: [`unexpected failure: ${err?.stack ?? err}`] };
}
process.stdout.write(`${JSON.stringify(result)}\n`);
process.exitCode = result.ok ? 0 : 1;
