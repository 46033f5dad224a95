// Validates glTF/GLB files with the Khronos glTF validator (pinned in package.json).
// Usage: node tests/js/validate.mjs FILE...
// Prints one JSON line per file: {file, numErrors, numWarnings, numInfos, messages}, where
// messages lists every issue as "SEVERITY CODE at POINTER: MESSAGE". Exits 1 if any file
// has an error (or cannot be read), 0 otherwise.
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import validator from 'gltf-validator';

const SEVERITY = ['error', 'warning', 'info', 'hint'];

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error('usage: node validate.mjs FILE...');
  process.exit(2);
}

let failed = false;
for (const file of files) {
  try {
    const bytes = new Uint8Array(await readFile(file));
    const report = await validator.validateBytes(bytes, {
      uri: path.basename(file),
      maxIssues: 0,
      // Resolve external resources beside the file, as a viewer would.
      externalResourceFunction: (uri) =>
        readFile(path.join(path.dirname(file), decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
    });
    const issues = report.issues;
    const messages = issues.messages.map(
      (m) => `${SEVERITY[m.severity] ?? m.severity} ${m.code} at ${m.pointer ?? '-'}: ${m.message}`,
    );
    console.log(JSON.stringify({
      file,
      numErrors: issues.numErrors,
      numWarnings: issues.numWarnings,
      numInfos: issues.numInfos,
      messages,
    }));
    if (issues.numErrors > 0) failed = true;
  } catch (e) {
    console.log(JSON.stringify({ file, numErrors: 1, numWarnings: 0, numInfos: 0, messages: [`error READ: ${e}`] }));
    failed = true;
  }
}
process.exit(failed ? 1 : 0);
