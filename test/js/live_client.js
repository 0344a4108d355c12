#!/usr/bin/env node
// A Foxglove WebSocket client written by nobody on this project: @foxglove/ws-protocol's
// FoxgloveClient over the `ws` package, offering the subprotocol foxglove-sdk 0.30 accepts.
// It subscribes to every advertised channel and prints one JSON object per line on stdout:
//   {"op":"advertise","channels":[{topic, encoding, schemaName, schemaEncoding}...]}
//   {"op":"message","topic":...,"logTimeNs":"...","message":{...decoded...}}
//   {"op":"time","timestampNs":"..."}            (the server's clock, first and every 100th)
// cdr channels are decoded with @foxglove/rosmsg2-serialization from their ros2msg schema,
// protobuf channels with protobufjs from their FileDescriptorSet, json channels as JSON.
//
// Usage: node live_client.js URL [--until TOPIC=N ...] [--timeout-s S] [--stall]
//                                [--subprotocol NAME]
//   --until        exit 0 once N messages of each TOPIC arrived (default: run until killed)
//   --stall        subscribe to everything, then never read again (a client that hangs)
//   --subprotocol  offer NAME instead of foxglove.sdk.v1 (e.g. the older foxglove.websocket.v1)
"use strict";

const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { parse } = require("@foxglove/rosmsg");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");
const protobuf = require("protobufjs");
require("protobufjs/ext/descriptor");
const WebSocket = require("ws");

const SUBPROTOCOL = "foxglove.sdk.v1";

function parseArgs(argv) {
  const args = {
    url: undefined,
    until: new Map(),
    timeoutS: 60,
    stall: false,
    subprotocol: SUBPROTOCOL,
  };
  for (let i = 0; i < argv.length; i++) {
    const arg = argv[i];
    if (arg === "--until") {
      const [topic, count] = argv[++i].split("=");
      args.until.set(topic, Number(count));
    } else if (arg === "--timeout-s") {
      args.timeoutS = Number(argv[++i]);
    } else if (arg === "--stall") {
      args.stall = true;
    } else if (arg === "--subprotocol") {
      args.subprotocol = argv[++i];
    } else if (args.url === undefined) {
      args.url = arg;
    } else {
      throw new Error(`unexpected argument ${arg}`);
    }
  }
  if (args.url === undefined) {
    throw new Error("usage: live_client.js URL [--until TOPIC=N ...] [--timeout-s S] [--stall]");
  }
  return args;
}

function decoderFor(channel) {
  if (channel.encoding === "cdr") {
    const reader = new MessageReader(parse(channel.schema, { ros2: true }));
    return (data) => reader.readMessage(data);
  }
  if (channel.encoding === "protobuf") {
    const root = protobuf.Root.fromDescriptor(Buffer.from(channel.schema, "base64"));
    const type = root.lookupType(channel.schemaName);
    return (data) =>
      type.toObject(type.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength)), {
        longs: String,
        enums: String,
        defaults: true,
      });
  }
  if (channel.encoding === "json") {
    const text = new TextDecoder();
    return (data) => JSON.parse(text.decode(data));
  }
  throw new Error(`channel ${channel.topic}: unsupported encoding ${channel.encoding}`);
}

function toJson(value) {
  return JSON.stringify(value, (_key, v) => {
    if (typeof v === "bigint") return v.toString();
    if (ArrayBuffer.isView(v) && !(v instanceof DataView)) return Array.from(v);
    return v;
  });
}

function main() {
  const args = parseArgs(process.argv.slice(2));
  const client = new FoxgloveClient({ ws: new WebSocket(args.url, [args.subprotocol]) });
  const bySubscription = new Map();
  const counts = new Map();
  let times = 0;

  const timer = setTimeout(() => {
    const seen = Object.fromEntries(counts);
    process.stderr.write(`live_client: timeout after ${args.timeoutS} s, seen ${toJson(seen)}\n`);
    process.exit(1);
  }, args.timeoutS * 1000);

  const done = () =>
    args.until.size > 0 &&
    [...args.until].every(([topic, n]) => (counts.get(topic) ?? 0) >= n);

  client.on("error", (error) => {
    process.stderr.write(`live_client: ${error.message ?? error}\n`);
    process.exit(1);
  });
  client.on("close", (event) => {
    process.stderr.write(`live_client: connection closed (${event.code})\n`);
    process.exit(done() ? 0 : 1);
  });
  client.on("advertise", (channels) => {
    process.stdout.write(
      toJson({
        op: "advertise",
        channels: channels.map((c) => ({
          topic: c.topic,
          encoding: c.encoding,
          schemaName: c.schemaName,
          schemaEncoding: c.schemaEncoding,
        })),
      }) + "\n",
    );
    for (const channel of channels) {
      const decode = decoderFor(channel);
      bySubscription.set(client.subscribe(channel.id), { topic: channel.topic, decode });
    }
    if (args.stall) {
      process.stdout.write(toJson({ op: "stalled" }) + "\n", () => {
        clearTimeout(timer);
        // Block the only thread: the socket is never read again, the process stays alive.
        Atomics.wait(new Int32Array(new SharedArrayBuffer(4)), 0, 0);
      });
    }
  });
  client.on("time", ({ timestamp }) => {
    if (times++ % 100 === 0) {
      process.stdout.write(toJson({ op: "time", timestampNs: timestamp }) + "\n");
    }
  });
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    const sub = bySubscription.get(subscriptionId);
    if (sub === undefined) return;
    const message = sub.decode(data);
    counts.set(sub.topic, (counts.get(sub.topic) ?? 0) + 1);
    process.stdout.write(
      toJson({ op: "message", topic: sub.topic, logTimeNs: timestamp, message }) + "\n",
    );
    if (done()) {
      clearTimeout(timer);
      client.close();
    }
  });
}

main();
