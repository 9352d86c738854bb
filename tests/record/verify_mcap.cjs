// A second, independent MCAP implementation checks our recordings: the
// TypeScript @mcap/core indexed reader (the one Foxglove uses) opens the file,
// reads every message with CRC checks, and each JSON message is validated
// against its channel's JSON Schema by the small validator below (the keywords
// Foxglove's and our schemas use: type, properties, required, items, const,
// oneOf, minimum, maximum).
//
// usage: node verify_mcap.cjs FILE.mcap   (NODE_PATH points at the node_modules)
// prints one JSON object: topics with counts and schema names, statistics,
// metadata and attachment names, and the first schema violations.
"use strict";

const fs = require("node:fs/promises");
const { McapIndexedReader } = require("@mcap/core");
const fzstd = require("fzstd");

function typeOk(type, value) {
  switch (type) {
    case "object":
      return value !== null && typeof value === "object" && !Array.isArray(value);
    case "array":
      return Array.isArray(value);
    case "number":
      return typeof value === "number";
    case "integer":
      return typeof value === "number" && Number.isInteger(value);
    case "string":
      return typeof value === "string";
    case "boolean":
      return typeof value === "boolean";
    default:
      return true;
  }
}

function validate(schema, value, path, errors) {
  if (errors.length > 20) return;
  if (schema.oneOf) {
    const ok = schema.oneOf.filter((s) => {
      const sub = [];
      validate(s, value, path, sub);
      return sub.length === 0;
    });
    if (ok.length !== 1) errors.push(`${path}: matches ${ok.length} of oneOf`);
  }
  if ("const" in schema && value !== schema.const) errors.push(`${path}: != const ${schema.const}`);
  if (schema.type) {
    const types = Array.isArray(schema.type) ? schema.type : [schema.type];
    if (!types.some((t) => typeOk(t, value))) {
      errors.push(`${path}: ${JSON.stringify(value)} is not ${types.join("|")}`);
      return;
    }
  }
  if (typeof value === "number") {
    if (schema.minimum !== undefined && value < schema.minimum) errors.push(`${path}: < minimum`);
    if (schema.maximum !== undefined && value > schema.maximum) errors.push(`${path}: > maximum`);
  }
  if (schema.required && value && typeof value === "object") {
    for (const key of schema.required) {
      if (!(key in value)) errors.push(`${path}: missing ${key}`);
    }
  }
  if (schema.properties && value && typeof value === "object") {
    for (const [key, sub] of Object.entries(schema.properties)) {
      if (key in value) validate(sub, value[key], `${path}.${key}`, errors);
    }
  }
  if (schema.items && Array.isArray(value)) {
    value.forEach((item, i) => validate(schema.items, item, `${path}[${i}]`, errors));
  }
}

async function main() {
  const file = process.argv[2];
  const handle = await fs.open(file, "r");
  const stat = await handle.stat();
  const readable = {
    size: async () => BigInt(stat.size),
    read: async (offset, length) => {
      const buffer = new Uint8Array(Number(length));
      await handle.read(buffer, 0, Number(length), Number(offset));
      return buffer;
    },
  };
  const reader = await McapIndexedReader.Initialize({
    readable,
    decompressHandlers: { zstd: (buffer) => fzstd.decompress(buffer) },
  });
  const decoder = new TextDecoder();
  const schemas = new Map();
  for (const [id, schema] of reader.schemasById) {
    schemas.set(id, { name: schema.name, encoding: schema.encoding, json: JSON.parse(decoder.decode(schema.data)) });
  }
  const topics = {};
  for (const channel of reader.channelsById.values()) {
    const schema = schemas.get(channel.schemaId);
    topics[channel.topic] = {
      count: 0,
      schemaName: schema ? schema.name : "",
      schemaEncoding: schema ? schema.encoding : "",
      messageEncoding: channel.messageEncoding,
      schemaTitle: schema && schema.json ? schema.json.title : null,
    };
  }
  const errors = [];
  let messages = 0;
  let lastTime = -1n;
  let outOfOrder = 0;
  for await (const message of reader.readMessages({ validateCrcs: true })) {
    const channel = reader.channelsById.get(message.channelId);
    const entry = topics[channel.topic];
    entry.count += 1;
    messages += 1;
    if (message.logTime < lastTime) outOfOrder += 1;
    lastTime = message.logTime;
    if (channel.messageEncoding === "json") {
      const schema = schemas.get(channel.schemaId);
      let value;
      try {
        value = JSON.parse(decoder.decode(message.data));
      } catch (err) {
        errors.push(`${channel.topic}: not JSON (${err.message})`);
        continue;
      }
      if (schema && schema.encoding === "jsonschema") {
        const found = [];
        validate(schema.json, value, channel.topic, found);
        errors.push(...found.slice(0, 3));
      }
    }
    if (errors.length > 20) break;
  }
  const metadata = [];
  for await (const record of reader.readMetadata()) metadata.push(record.name);
  const attachments = [];
  for await (const record of reader.readAttachments({ validateCrcs: true })) {
    attachments.push({ name: record.name, mediaType: record.mediaType, bytes: record.data.length });
  }
  const stats = reader.statistics;
  const result = {
    messages,
    outOfOrder,
    topics,
    statistics: stats
      ? {
          messageCount: Number(stats.messageCount),
          channelCount: stats.channelCount,
          chunkCount: stats.chunkCount,
          perChannel: Object.fromEntries(
            [...stats.channelMessageCounts].map(([id, n]) => [reader.channelsById.get(id).topic, Number(n)]),
          ),
        }
      : null,
    metadata,
    attachments,
    library: reader.header.library,
    errors,
  };
  process.stdout.write(JSON.stringify(result) + "\n");
  await handle.close();
}

main().catch((err) => {
  process.stderr.write(`verify_mcap: ${err && err.message ? err.message : err}\n`);
  process.exit(1);
});
