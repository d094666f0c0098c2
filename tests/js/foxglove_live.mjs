// Subscribes to a live cobench Foxglove server with @foxglove/ws-protocol's client, the way the
// Foxglove app does, and decodes each message from its channel's own schema: ros2msg + CDR with
// @foxglove/rosmsg2-serialization, protobuf (foxglove.SceneUpdate) with protobufjs and the
// advertised FileDescriptorSet, JSON with JSON.parse. Then it misbehaves (text that is not the
// protocol, a subscription to a channel that does not exist) and checks that the server answers
// with an error status and keeps sending on the good subscriptions.
//
//   node foxglove_live.mjs ws://127.0.0.1:PORT TOPIC [TOPIC ...]
//
// Prints one JSON object: per topic its schema name, encodings, the number of messages decoded
// before and after the bad input and the first decoded message (truncated); the statuses; and
// the channels advertised. Exits 1 if a topic got nothing within the time limit.

import wsProtocol from "@foxglove/ws-protocol";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;
const [url, ...topics] = process.argv.slice(2);
const LIMIT_MS = 45000;
const textDecoder = new TextDecoder();

function decoderFor(channel) {
  if (channel.encoding === "cdr" && channel.schemaEncoding === "ros2msg") {
    const reader = new MessageReader(parse(channel.schema, { ros2: true }));
    return (bytes) => reader.readMessage(bytes);
  }
  if (channel.encoding === "protobuf") {
    const set = descriptor.FileDescriptorSet.decode(Buffer.from(channel.schema, "base64"));
    const type = protobuf.Root.fromDescriptor(set).lookupType(channel.schemaName);
    return (bytes) => type.toObject(type.decode(bytes), { longs: Number, defaults: true });
  }
  if (channel.encoding === "json") {
    return (bytes) => JSON.parse(textDecoder.decode(bytes));
  }
  throw new Error(`no decoder for ${channel.topic}: ${channel.encoding}/${channel.schemaEncoding}`);
}

function brief(value) {
  const text = JSON.stringify(value, (_key, item) =>
    typeof item === "bigint" ? Number(item) : ArrayBuffer.isView(item) ? Array.from(item).slice(0, 64) : item,
  );
  return JSON.parse(text.length > 200000 ? JSON.stringify(text.slice(0, 200000)) : text);
}

// foxglove-sdk's server speaks the protocol under the name "foxglove.sdk.v1"; the client library
// names it "foxglove.websocket.v1". Offer both, as the Foxglove app does.
const ws = new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const channels = new Map(); // id -> channel
const bySubscription = new Map(); // subscription id -> { topic, decode }
const result = { topics: {}, statuses: [], advertised: [], errors: [], misbehaved: false };
for (const topic of topics) {
  result.topics[topic] = { before: 0, after: 0 };
}

function done() {
  // every topic served again after the bad input, and both refusals answered
  const refusals = result.statuses.filter((status) => status.level === 2).length;
  return refusals >= 2 && topics.every((topic) => result.topics[topic].after > 0);
}

function finish(code) {
  console.log(JSON.stringify(result));
  client.close();
  process.exit(code);
}

client.on("advertise", (advertised) => {
  for (const channel of advertised) {
    channels.set(channel.id, channel);
    result.advertised.push(channel.topic);
    if (topics.includes(channel.topic)) {
      const entry = result.topics[channel.topic];
      entry.schemaName = channel.schemaName;
      entry.encoding = channel.encoding;
      entry.schemaEncoding = channel.schemaEncoding;
      bySubscription.set(client.subscribe(channel.id), { topic: channel.topic, decode: decoderFor(channel) });
    }
  }
});

client.on("status", (status) => {
  result.statuses.push({ level: status.level, message: status.message });
});

client.on("message", ({ subscriptionId, data }) => {
  const subscription = bySubscription.get(subscriptionId);
  if (subscription === undefined) {
    return;
  }
  const entry = result.topics[subscription.topic];
  try {
    const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
    const message = subscription.decode(bytes);
    if (entry.first === undefined) {
      entry.first = brief(message);
    }
    entry[result.misbehaved ? "after" : "before"] += 1;
  } catch (error) {
    result.errors.push(`${subscription.topic}: ${error}`);
  }
  if (!result.misbehaved && topics.every((topic) => result.topics[topic].before > 0)) {
    result.misbehaved = true;
    ws.send("this is not the Foxglove protocol");
    ws.send(JSON.stringify({ op: "subscribe", subscriptions: [{ id: 424242, channelId: 987654 }] }));
  }
  if (done()) {
    finish(0);
  }
});

client.on("status", () => {
  if (done()) {
    finish(0);
  }
});

client.on("error", (error) => result.errors.push(String(error)));
client.on("close", () => finish(done() ? 0 : 1));
setTimeout(() => finish(done() ? 0 : 1), LIMIT_MS);
