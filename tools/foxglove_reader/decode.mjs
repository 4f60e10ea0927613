// Decode every message of MCAP files with the libraries Foxglove Studio itself uses:
// @mcap/core (records, zstd chunks through fzstd), @foxglove/rosmsg (the ros2msg schema
// text stored in the file) and @foxglove/rosmsg2-serialization (CDR). No project code.
//
//   node tools/foxglove_reader/decode.mjs FILE.mcap...
//
// Prints one JSON object: per topic its schema, message count and the first message (bigint
// fields as strings). Exits 1 when a message fails to decode or a schema is not ros2msg.
import { readFileSync } from 'node:fs';
import { McapStreamReader } from '@mcap/core';
import { parse } from '@foxglove/rosmsg';
import { MessageReader } from '@foxglove/rosmsg2-serialization';
import { decompress } from 'fzstd';

const result = {};
let failures = 0;
for (const path of process.argv.slice(2)) {
  const reader = new McapStreamReader({
    decompressHandlers: { zstd: (data, size) => decompress(data, new Uint8Array(Number(size))) },
  });
  reader.append(readFileSync(path));
  const schemas = new Map();
  const channels = new Map();
  for (let record; (record = reader.nextRecord()) !== undefined;) {
    if (record.type === 'Schema') {
      schemas.set(record.id, record);
    } else if (record.type === 'Channel') {
      const schema = schemas.get(record.schemaId);
      if (schema.encoding !== 'ros2msg') {
        console.error(`${record.topic}: schema encoding ${schema.encoding}`);
        failures += 1;
        continue;
      }
      const text = new TextDecoder().decode(schema.data);
      channels.set(record.id, {
        topic: record.topic, schema: schema.name,
        reader: new MessageReader(parse(text, { ros2: true })),
      });
    } else if (record.type === 'Message') {
      const channel = channels.get(record.channelId);
      const entry = (result[channel.topic] ??= { schema: channel.schema, count: 0 });
      try {
        const message = channel.reader.readMessage(record.data);
        entry.count += 1;
        entry.first ??= message;
      } catch (error) {
        console.error(`${channel.topic}: ${error}`);
        failures += 1;
      }
    }
  }
}
console.log(JSON.stringify(result, (k, v) => (typeof v === 'bigint' ? v.toString() : v)));
process.exit(failures ? 1 : 0);
