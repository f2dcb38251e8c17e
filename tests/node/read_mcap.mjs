// Reads an MCAP with Foxglove's TypeScript reader (@mcap/core), as Foxglove does, and prints JSON:
// the header, every channel with its schema and message counts (indexed reader and stream reader),
// and each message decoded: protobuf through its FileDescriptorSet (protobufjs, via @mcap/support),
// JSON with JSON.parse. Usage: node read_mcap.mjs FILE.mcap
import { open, readFile } from "node:fs/promises";

import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers, protobufFromBinaryDescriptor } from "@mcap/support";

function summarise(schema, message) {
  if (schema.encoding === "jsonschema") {
    const obj = JSON.parse(new TextDecoder().decode(message.data));
    return { frame_index: obj.frame_index, status: obj.status, lanenet_lanes: obj.lanenet_lanes };
  }
  const root = protobufFromBinaryDescriptor(schema.data);
  const type = root.lookupType(schema.name);
  const obj = type.toObject(type.decode(message.data), { longs: String, enums: String, defaults: true });
  if (schema.name === "foxglove.CompressedImage") {
    return { format: obj.format, bytes: obj.data.length, frame_id: obj.frame_id ?? obj.frameId };
  }
  if (schema.name === "foxglove.ImageAnnotations") {
    return {
      points: obj.points.map((p) => ({ type: p.type, n: p.points.length, first: p.points[0] })),
      texts: obj.texts.map((t) => t.text),
    };
  }
  return {};
}

async function main() {
  const path = process.argv[2];
  const decompressHandlers = await loadDecompressHandlers();
  const handle = await open(path, "r");
  const out = { channels: {}, compressions: [] };
  try {
    const reader = await McapIndexedReader.Initialize({
      readable: new FileHandleReadable(handle),
      decompressHandlers,
    });
    out.profile = reader.header.profile;
    out.library = reader.header.library;
    out.compressions = [...new Set(reader.chunkIndexes.map((c) => c.compression))];
    out.statisticsMessageCount = Number(reader.statistics?.messageCount ?? -1);
    for (const channel of reader.channelsById.values()) {
      const schema = reader.schemasById.get(channel.schemaId);
      out.channels[channel.topic] = {
        schemaName: schema.name,
        schemaEncoding: schema.encoding,
        messageEncoding: channel.messageEncoding,
        indexedCount: 0,
        streamCount: 0,
        messages: [],
      };
    }
    for await (const message of reader.readMessages({ validateCrcs: true })) {
      const channel = reader.channelsById.get(message.channelId);
      const entry = out.channels[channel.topic];
      entry.indexedCount += 1;
      entry.messages.push({
        logTime: message.logTime.toString(),
        publishTime: message.publishTime.toString(),
        sequence: message.sequence,
        ...summarise(reader.schemasById.get(channel.schemaId), message),
      });
    }
  } finally {
    await handle.close();
  }
  // The stream reader parses every record front to back, as a player without the index would.
  const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  stream.append(await readFile(path));
  const topics = new Map();
  for (let record; (record = stream.nextRecord()); ) {
    if (record.type === "Channel") topics.set(record.id, record.topic);
    if (record.type === "Message") out.channels[topics.get(record.channelId)].streamCount += 1;
  }
  out.streamDone = stream.done();
  process.stdout.write(JSON.stringify(out));
}

main().catch((err) => {
  process.stderr.write(`${err?.stack ?? err}\n`);
  process.exit(1);
});
