// Khronos glTF-Validator (npm `gltf-validator`) over .gltf/.glb files, under Node.
//
//   NODE_PATH=DIR/node_modules node tools/validate_gltf.mjs FILE... [--json]
//
// DIR is where `npm install gltf-validator` was run (outside the repository, or a
// gitignored node_modules). Prints one line per file: errors, warnings, infos,
// hints and the first messages; --json prints the reports' summaries as JSON.
// Exit status 1 when any file has an error.
import { createRequire } from "module";
import fs from "fs";
import path from "path";

const require = createRequire(path.join(process.cwd(), "x.js"));
const validator = require("gltf-validator");

const args = process.argv.slice(2);
const asJson = args.includes("--json");
const files = args.filter((a) => a !== "--json");
let failed = false;
const out = [];
for (const file of files) {
  const data = new Uint8Array(fs.readFileSync(file));
  const dir = path.dirname(file);
  const report = await validator.validateBytes(data, {
    uri: path.basename(file),
    maxIssues: 200,
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        fs.readFile(path.join(dir, decodeURIComponent(uri)), (err, buf) =>
          err ? reject(err.toString()) : resolve(new Uint8Array(buf)));
      }),
  });
  const i = report.issues;
  failed ||= i.numErrors > 0;
  const messages = i.messages.slice(0, 12).map(
    (m) => `${["E", "W", "I", "H"][m.severity]} ${m.code} ${m.pointer || ""} ${m.message}`);
  out.push({ file, errors: i.numErrors, warnings: i.numWarnings, infos: i.numInfos,
             hints: i.numHints, messages });
  if (!asJson) {
    console.log(`${file}: ${i.numErrors} errors, ${i.numWarnings} warnings, ` +
                `${i.numInfos} infos, ${i.numHints} hints`);
    for (const m of messages) console.log(`  ${m}`);
  }
}
if (asJson) console.log(JSON.stringify(out));
process.exit(failed ? 1 : 0);
