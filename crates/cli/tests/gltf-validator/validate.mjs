// Validates a .glb or .gltf file (its .bin and other external resources read from beside it)
// with the Khronos glTF validator and prints the report as JSON on standard output.
// Usage: node validate.mjs FILE. Exit 0 when the validator ran (whatever it reports), 2 when
// it could not read or recognise the file.
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const file = process.argv[2];
if (!file) {
  console.error("usage: node validate.mjs FILE.glb|FILE.gltf");
  process.exit(2);
}
try {
  const report = await validator.validateBytes(new Uint8Array(await readFile(file)), {
    uri: path.basename(file),
    maxIssues: 100,
    externalResourceFunction: async (uri) =>
      new Uint8Array(await readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)))),
  });
  console.log(JSON.stringify(report));
} catch (e) {
  console.error(`cannot validate ${file}: ${e}`);
  process.exit(2);
}
