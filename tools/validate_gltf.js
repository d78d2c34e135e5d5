#!/usr/bin/env node
// Validates a glTF 2.0 file (.gltf or .glb) with the Khronos glTF-Validator (npm `gltf-validator`).
//   node tools/validate_gltf.js FILE [--report]
// Prints "errors E warnings W infos I hints H" and the issues (the full JSON report with --report).
// Exit 0: no errors; 1: errors; 2: bad usage or unreadable file; 3: gltf-validator is not installed.
// The validator is looked up in $EXO_GLTF_VALIDATOR_DIR, then .ci/node/node_modules (where
// .ci/run installs it), then Node's usual paths.
'use strict';
const fs = require('fs');
const path = require('path');

function loadValidator() {
  const dirs = [];
  if (process.env.EXO_GLTF_VALIDATOR_DIR) dirs.push(process.env.EXO_GLTF_VALIDATOR_DIR);
  dirs.push(path.join(__dirname, '..', '.ci', 'node', 'node_modules'));
  for (const d of dirs) {
    try { return require(require.resolve('gltf-validator', { paths: [d] })); } catch (e) { /* next */ }
  }
  try { return require('gltf-validator'); } catch (e) { return null; }
}

const args = process.argv.slice(2);
const file = args.find((a) => !a.startsWith('--'));
if (!file) {
  console.error('usage: validate_gltf.js FILE [--report]');
  process.exit(2);
}
const validator = loadValidator();
if (!validator) {
  console.error('validate_gltf: gltf-validator is not installed (npm install --prefix .ci/node gltf-validator)');
  process.exit(3);
}
let bytes;
try {
  bytes = new Uint8Array(fs.readFileSync(file));
} catch (e) {
  console.error(`validate_gltf: ${file}: ${e.message}`);
  process.exit(2);
}
const dir = path.dirname(file);
validator.validateBytes(bytes, {
  uri: path.basename(file),
  maxIssues: 0,
  externalResourceFunction: (uri) => new Promise((resolve, reject) => {
    fs.readFile(path.join(dir, decodeURIComponent(uri)), (err, data) => (err ? reject(err.toString()) : resolve(new Uint8Array(data))));
  }),
}).then((report) => {
  const i = report.issues;
  console.log(`errors ${i.numErrors} warnings ${i.numWarnings} infos ${i.numInfos} hints ${i.numHints}`);
  for (const m of i.messages.slice(0, 50)) console.log(`  [${m.severity}] ${m.code} ${m.pointer || ''}: ${m.message}`);
  if (args.includes('--report')) console.log(JSON.stringify(report, null, 2));
  process.exit(i.numErrors > 0 ? 1 : 0);
}, (err) => {
  console.error(`validate_gltf: ${file}: ${err}`);
  process.exit(1);
});
