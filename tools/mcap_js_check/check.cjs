// Usage: (cd tools/mcap_js_check && npm install) && node tools/mcap_js_check/check.cjs RECORDING.mcap
// Read a tactrl recording with Foxglove's TypeScript MCAP reader and decode every channel's
// messages with protobufjs from the schema embedded in the file.
const fs = require("fs");
const { McapIndexedReader } = require("@mcap/core");
const zstd = require("@foxglove/wasm-zstd");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

async function main() {
  await zstd.isLoaded;
  const buf = fs.readFileSync(process.argv[2]);
  const readable = { size: async () => BigInt(buf.length),
                     read: async (off, len) => new Uint8Array(buf.buffer, buf.byteOffset + Number(off), Number(len)) };
  const reader = await McapIndexedReader.Initialize({ readable,
    decompressHandlers: { zstd: (data, size) => zstd.decompress(data, Number(size)) } });
  const types = new Map();
  for (const [id, ch] of reader.channelsById) {
    const schema = reader.schemasById.get(ch.schemaId);
    const fds = descriptor.FileDescriptorSet.decode(schema.data);
    const root = protobuf.Root.fromDescriptor(fds);
    types.set(id, { topic: ch.topic, type: root.lookupType(schema.name), count: 0, sample: null });
  }
  for await (const msg of reader.readMessages()) {
    const t = types.get(msg.channelId);
    const decoded = t.type.decode(msg.data);
    t.count++;
    if (!t.sample) t.sample = t.type.toObject(decoded, { longs: String });
  }
  for (const t of types.values()) {
    const s = JSON.stringify(t.sample).slice(0, 110);
    console.log(`${t.topic.padEnd(24)} ${String(t.count).padStart(6)}  ${s}`);
  }
}
main().catch((e) => { console.error(e); process.exit(1); });
