#!/usr/bin/env node
// Validates glTF / GLB files with the Khronos glTF-Validator (npm `gltf-validator`, through
// its `validateBytes` API). Install once with `npm install --prefix scripts`.
//
// Usage: node scripts/validate_gltf.mjs FILE.glb [FILE2.glb ...] [--json]
// Prints one summary line per file (errors, warnings, infos, hints, and every error and
// warning message with its JSON pointer). Exit status 0 only when every file has 0 errors
// and 0 warnings; 1 otherwise; 2 on usage or I/O errors. `--json` prints the full reports.
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const args = process.argv.slice(2);
const json = args.includes("--json");
const files = args.filter((a) => a !== "--json");
if (files.length === 0 || args.includes("--help")) {
  console.error("usage: node scripts/validate_gltf.mjs FILE.glb [...] [--json]");
  process.exit(2);
}

let failed = false;
const reports = [];
for (const file of files) {
  let bytes;
  try {
    bytes = new Uint8Array(await readFile(file));
  } catch (err) {
    console.error(`${file}: ${err.message}`);
    process.exit(2);
  }
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 1000,
    // External resources are not expected in a GLB; refuse to read any.
    externalResourceFunction: (uri) =>
      Promise.reject(new Error(`external resource ${uri} not allowed`)),
  });
  const i = report.issues;
  console.log(
    `${file}: ${i.numErrors} errors, ${i.numWarnings} warnings, ${i.numInfos} infos, ${i.numHints} hints`,
  );
  for (const m of i.messages) {
    if (m.severity <= 1) {
      const kind = m.severity === 0 ? "error" : "warning";
      console.log(`  ${kind} ${m.code} at ${m.pointer ?? "-"}: ${m.message}`);
    }
  }
  if (i.numErrors > 0 || i.numWarnings > 0) failed = true;
  reports.push(report);
}
if (json) console.log(JSON.stringify(reports, null, 2));
process.exit(failed ? 1 : 0);
