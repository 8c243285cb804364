// The project's bags and live view through Foxglove's own JavaScript readers
// (the versions package-lock.json pins), run by tests/js_check.py:
//
//   node check.mjs bags BAG...      open each bag (a folder with one .mcap, or the .mcap)
//                                   with @mcap/core's indexed reader, decode every message
//                                   of every channel with @foxglove/rosmsg2-serialization
//                                   from the bag's own ros2msg schema text
//   node check.mjs live URL SECONDS connect a @foxglove/ws-protocol client, subscribe to
//                                   /tf and /rov/path, collect the server's time messages
//
// Each prints one JSON document on stdout (what it read, for the Python test to
// compare with rosbags and the bag); an error is one line on stderr and exit 1.
import { readFileSync, readdirSync, statSync } from "node:fs";
import { open } from "node:fs/promises";
import path from "node:path";
import { fileURLToPath } from "node:url";

import { McapIndexedReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers } from "@mcap/support";
import { parse as parseMessageDefinition } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;   // a CommonJS module: its exports by default
const HERE = path.dirname(fileURLToPath(import.meta.url));
const VIEWER_TOPICS = ["/tf", "/tf_static", "/robot_description", "/rov/odom", "/rov/path",
  "/rov/reference_path"];

function versions() {
  const out = { node: process.versions.node };
  for (const name of ["@foxglove/ws-protocol", "@mcap/core", "@mcap/nodejs", "@mcap/support",
    "@foxglove/rosmsg", "@foxglove/rosmsg2-serialization", "@foxglove/cdr", "ws"]) {
    const pkg = JSON.parse(readFileSync(path.join(HERE, "node_modules", name, "package.json")));
    out[name] = pkg.version;
  }
  return out;
}

function readerFor(schema) {
  if (schema.encoding !== "ros2msg") {
    throw new Error(`schema ${schema.name}: encoding ${schema.encoding}, not ros2msg`);
  }
  const text = new TextDecoder().decode(schema.data);
  return new MessageReader(parseMessageDefinition(text, { ros2: true }));
}

const ns = (t) => BigInt(t.sec) * 1000000000n + BigInt(t.nanosec);
const xyz = (v) => [v.x, v.y, v.z];
const xyzw = (q) => [q.x, q.y, q.z, q.w];
const transform = (t) => ({
  parent: t.header.frame_id, child: t.child_frame_id, stamp_ns: ns(t.header.stamp).toString(),
  translation: xyz(t.transform.translation), rotation: xyzw(t.transform.rotation),
});

function mcapOf(bag) {
  if (statSync(bag).isFile()) return bag;
  const files = readdirSync(bag).filter((f) => f.endsWith(".mcap"));
  if (files.length !== 1) throw new Error(`${bag}: ${files.length} .mcap files, want 1`);
  return path.join(bag, files[0]);
}

async function readBag(bag, decompressHandlers) {
  const handle = await open(mcapOf(bag), "r");
  try {
    const reader = await McapIndexedReader.Initialize({
      readable: new FileHandleReadable(handle), decompressHandlers,
    });
    const topics = {};
    const readers = new Map();
    for (const [id, ch] of reader.channelsById) {
      const schema = reader.schemasById.get(ch.schemaId);
      readers.set(id, readerFor(schema));
      topics[ch.topic] = {
        type: schema.name, message_encoding: ch.messageEncoding, count: 0,
        offered_qos_profiles: ch.metadata.get("offered_qos_profiles") ?? null,
        topic_type_hash: ch.metadata.get("topic_type_hash") ?? null,
      };
    }
    const out = { header: reader.header, topics, statistics_count:
      reader.statistics ? reader.statistics.messageCount.toString() : null };
    const last = {};
    let decoded = 0;
    for await (const m of reader.readMessages()) {
      const ch = reader.channelsById.get(m.channelId);
      const msg = readers.get(m.channelId).readMessage(m.data);   // every message decoded
      decoded += 1;
      topics[ch.topic].count += 1;
      if (VIEWER_TOPICS.includes(ch.topic)) {
        if (ch.topic === "/tf_static") {
          (out.tf_static ??= []).push(...msg.transforms.map(transform));
        } else {
          last[ch.topic] = { msg, log_time: m.logTime };
        }
      }
    }
    out.decoded = decoded;
    if (last["/tf"]) out.tf_last = last["/tf"].msg.transforms.map(transform);
    if (last["/robot_description"]) {
      const urdf = last["/robot_description"].msg.data;
      out.robot_description = { length: urdf.length, root_link:
        (urdf.match(/<link\s+name="([^"]+)"/) || [])[1] ?? null };
    }
    if (last["/rov/odom"]) {
      const o = last["/rov/odom"].msg;
      out.odom_last = { stamp_ns: ns(o.header.stamp).toString(), frame: o.header.frame_id,
        child: o.child_frame_id, position: xyz(o.pose.pose.position),
        orientation: xyzw(o.pose.pose.orientation) };
    }
    out.paths = {};
    for (const topic of ["/rov/path", "/rov/reference_path"]) {
      if (!last[topic]) continue;
      const p = last[topic].msg;
      out.paths[topic] = { frame: p.header.frame_id, stamp_ns: ns(p.header.stamp).toString(),
        poses: p.poses.length,
        first: p.poses.length ? xyz(p.poses[0].pose.position) : null,
        last: p.poses.length ? xyz(p.poses[p.poses.length - 1].pose.position) : null,
        last_stamp_ns: p.poses.length
          ? ns(p.poses[p.poses.length - 1].header.stamp).toString() : null };
    }
    out.metadata = [];
    for await (const md of reader.readMetadata()) out.metadata.push(md.name);
    return out;
  } finally {
    await handle.close();
  }
}

async function bags(paths) {
  const decompressHandlers = await loadDecompressHandlers();
  const out = { versions: versions(), bags: {} };
  for (const bag of paths) out.bags[bag] = await readBag(bag, decompressHandlers);
  return out;
}

function live(url, seconds) {
  // ws-protocol 0.8.0's client takes the socket the caller opens; the server
  // (foxglove-sdk 0.30.3) accepts the subprotocol foxglove.sdk.v1
  const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
  const client = new FoxgloveClient({ ws });
  const out = { versions: versions(), url, subprotocol: null, server_info: null, times: [],
    messages: {}, channels: {} };
  const want = ["/tf", "/rov/path", "/rov/odom"];
  const subs = new Map();   // subscription id -> [topic, MessageReader]
  return new Promise((resolve, reject) => {
    const finish = () => { clearTimeout(timer); client.close(); resolve(out); };
    const timer = setTimeout(finish, seconds * 1000);
    const enough = () => out.times.length >= 5 && (out.messages["/tf"] ?? []).length >= 5
      && (out.messages["/rov/path"] ?? []).length >= 1;
    client.on("open", () => { out.subprotocol = ws.protocol; });
    client.on("error", (e) => { clearTimeout(timer); reject(e); });
    client.on("serverInfo", (info) => {
      out.server_info = { name: info.name, capabilities: info.capabilities };
    });
    client.on("advertise", (channels) => {
      for (const ch of channels) {
        out.channels[ch.topic] = { encoding: ch.encoding, schemaName: ch.schemaName,
          schemaEncoding: ch.schemaEncoding };
        if (!want.includes(ch.topic)) continue;
        const reader = readerFor({ encoding: ch.schemaEncoding, name: ch.schemaName,
          data: new TextEncoder().encode(ch.schema) });
        subs.set(client.subscribe(ch.id), [ch.topic, reader]);
      }
    });
    client.on("time", (t) => { out.times.push(t.timestamp.toString()); if (enough()) finish(); });
    client.on("message", ({ subscriptionId, timestamp, data }) => {
      const [topic, reader] = subs.get(subscriptionId);
      const msg = reader.readMessage(new Uint8Array(data.buffer, data.byteOffset,
        data.byteLength));
      const list = (out.messages[topic] ??= []);
      if (topic === "/tf") list.push({ log_time: timestamp.toString(),
        transforms: msg.transforms.map(transform) });
      else if (topic === "/rov/path") list.push({ frame: msg.header.frame_id,
        poses: msg.poses.length });
      else list.push({ log_time: timestamp.toString(), position: xyz(msg.pose.pose.position) });
      if (enough()) finish();
    });
  });
}

const [mode, ...rest] = process.argv.slice(2);
try {
  let result;
  if (mode === "bags" && rest.length) result = await bags(rest);
  else if (mode === "live" && rest.length === 2) result = await live(rest[0], Number(rest[1]));
  else throw new Error("usage: node check.mjs bags BAG... | live URL SECONDS");
  process.stdout.write(JSON.stringify(result, (k, v) => (typeof v === "bigint"
    ? v.toString() : v)) + "\n");
  process.exit(0);
} catch (e) {
  process.stderr.write(`check.mjs: ${e && e.message ? e.message : e}\n`);
  process.exit(1);
}
