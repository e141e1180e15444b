// An independent Foxglove WebSocket client: @foxglove/ws-protocol's FoxgloveClient on the `ws`
// package, decoding with @foxglove/rosmsg (the advertised ros2msg schema) and
// @foxglove/rosmsg2-serialization (CDR), as the Foxglove app does.
//   node foxglove_client.js URL SECONDS TOPIC [TOPIC ...]
// Prints one JSON object: per topic the message count and the last message decoded.
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { parse } = require("@foxglove/rosmsg");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");
const WebSocket = require("ws");

const [url, seconds, ...topics] = process.argv.slice(2);
// foxglove-sdk 0.30 serves the protocol under its current name; the client accepts any
// subprotocol compatible with the spec (its documentation says so)
const ws = new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const subs = new Map();           // subscription id -> {topic, reader}
const out = { subprotocol: null, channels: {}, topics: {} };

client.on("open", () => { out.subprotocol = ws.protocol; });
client.on("advertise", (channels) => {
  for (const ch of channels) {
    out.channels[ch.topic] = { schemaName: ch.schemaName, encoding: ch.encoding, schemaEncoding: ch.schemaEncoding };
    if (!topics.includes(ch.topic)) continue;
    const reader = new MessageReader(parse(ch.schema, { ros2: true }));
    const id = client.subscribe(ch.id);
    subs.set(id, { topic: ch.topic, reader });
    out.topics[ch.topic] = { count: 0, last: null };
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const sub = subs.get(subscriptionId);
  if (!sub) return;
  const msg = sub.reader.readMessage(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  const t = out.topics[sub.topic];
  t.count += 1;
  t.last = msg;
});
client.on("error", (err) => { out.error = String(err && err.message || err); });
setTimeout(() => {
  process.stdout.write(JSON.stringify(out, (k, v) => (typeof v === "bigint" ? Number(v) : ArrayBuffer.isView(v) ? Array.from(v) : v)));
  ws.close();
  process.exit(0);
}, Number(seconds) * 1000);
