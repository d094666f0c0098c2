// Decodes every message of every channel of a cobench MCAP recording the way Foxglove would:
// @mcap/core reads the file (zstd chunks through fzstd, lz4 or uncompressed ones too), each
// ros2msg channel is decoded from the schema written in the file (@foxglove/rosmsg parses it,
// @foxglove/rosmsg2-serialization reads the CDR), each JSON channel with JSON.parse.
//
// Usage: node decode_recording.mjs FILE.mcap
// Prints one JSON object: {file, profile, compression, messages, errors, channels: {topic:
// {messageEncoding, schema, schemaEncoding, messages, decoded, last}}}, `last` being the
// channel's last decoded message (arrays longer than LONG shown as {"length": n}). Exits 1 if a
// message could not be decoded (the errors say which), 2 if the file cannot be read.

import { open } from "node:fs/promises";

import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { decompress as zstdDecompress } from "fzstd";

const LONG = 256;
const MAX_ERRORS = 20;

function fileReadable(handle, size) {
  return {
    size: async () => BigInt(size),
    read: async (offset, length) => {
      const buffer = new Uint8Array(Number(length));
      const { bytesRead } = await handle.read(buffer, 0, buffer.length, Number(offset));
      if (bytesRead !== buffer.length) {
        throw new Error(`short read at ${offset}: ${bytesRead} of ${length} bytes`);
      }
      return buffer;
    },
  };
}

const decompressHandlers = {
  zstd: (buffer, size) => {
    const out = zstdDecompress(buffer);
    if (BigInt(out.length) !== size) {
      throw new Error(`zstd chunk: ${out.length} bytes, the chunk says ${size}`);
    }
    return out;
  },
};

// JSON-able copies: bigints as numbers, typed arrays as arrays, long arrays as their length.
function plain(value) {
  if (typeof value === "bigint") return Number(value);
  if (ArrayBuffer.isView(value) || Array.isArray(value)) {
    if (value.length > LONG) return { length: value.length };
    return Array.from(value, plain);
  }
  if (value !== null && typeof value === "object") {
    return Object.fromEntries(Object.entries(value).map(([k, v]) => [k, plain(v)]));
  }
  return value;
}

function decoderFor(channel, schema) {
  if (channel.messageEncoding === "json") {
    const text = new TextDecoder("utf-8", { fatal: true });
    return (data) => JSON.parse(text.decode(data));
  }
  if (channel.messageEncoding === "cdr" && schema?.encoding === "ros2msg") {
    const definitions = parse(new TextDecoder().decode(schema.data), { ros2: true });
    const reader = new MessageReader(definitions);
    return (data) => {
      const message = reader.readMessage(data);
      const trailing = data.byteLength - reader.lastReadByteLength();
      if (trailing > 3) {  // CDR pads to 4 bytes at most; more is a schema that does not fit
        throw new Error(`${trailing} bytes left over after the message: the schema does not fit`);
      }
      return message;
    };
  }
  const what = schema ? `${schema.encoding} schema ${schema.name}` : "no schema";
  throw new Error(`cannot decode message encoding ${channel.messageEncoding} with ${what}`);
}

async function main(path) {
  const handle = await open(path, "r");
  try {
    const { size } = await handle.stat();
    const reader = await McapIndexedReader.Initialize({
      readable: fileReadable(handle, size),
      decompressHandlers,
    });
    const channels = {};
    const decoders = new Map();
    const errors = [];
    for (const channel of reader.channelsById.values()) {
      const schema = reader.schemasById.get(channel.schemaId);
      channels[channel.topic] = {
        messageEncoding: channel.messageEncoding,
        schema: schema?.name ?? null,
        schemaEncoding: schema?.encoding ?? null,
        messages: 0,
        decoded: 0,
        last: null,
      };
      try {
        decoders.set(channel.id, decoderFor(channel, schema));
      } catch (error) {
        errors.push(`${channel.topic}: ${error.message}`);
      }
    }
    let messages = 0;
    for await (const message of reader.readMessages({ validateCrcs: true })) {
      messages += 1;
      const channel = reader.channelsById.get(message.channelId);
      const entry = channels[channel.topic];
      entry.messages += 1;
      const decode = decoders.get(channel.id);
      if (decode === undefined) continue;
      try {
        entry.last = plain(decode(message.data));
        entry.decoded += 1;
      } catch (error) {
        if (errors.length < MAX_ERRORS) {
          errors.push(`${channel.topic} message ${entry.messages}: ${error.message}`);
        }
      }
    }
    const compression = [...new Set(reader.chunkIndexes.map((c) => c.compression))].sort();
    const summary = {
      file: path,
      profile: reader.header.profile,
      compression,
      messages,
      errors,
      channels,
    };
    process.stdout.write(JSON.stringify(summary) + "\n");
    return errors.length === 0 ? 0 : 1;
  } finally {
    await handle.close();
  }
}

const [path] = process.argv.slice(2);
if (path === undefined) {
  process.stderr.write("usage: node decode_recording.mjs FILE.mcap\n");
  process.exit(2);
}
main(path).then(
  (code) => process.exit(code),
  (error) => {
    process.stderr.write(`cannot read ${path}: ${error.stack ?? error}\n`);
    process.exit(2);
  },
);
