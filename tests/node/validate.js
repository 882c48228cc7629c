// Validate one glTF/GLB file with the Khronos glTF Validator; print a JSON summary on stdout.
// Usage: node validate.js <file>   (exit 0 when the validator ran, whatever it found)
"use strict";
const fs = require("fs");
const path = require("path");
const validator = require("gltf-validator");

const file = path.resolve(process.argv[2]);
validator
  .validateBytes(new Uint8Array(fs.readFileSync(file)), {
    uri: path.basename(file),
    maxIssues: 200,
    externalResourceFunction: (uri) =>
      fs.promises.readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))),
  })
  .then((report) => {
    const issues = report.issues;
    console.log(
      JSON.stringify({
        validatorVersion: report.validatorVersion,
        numErrors: issues.numErrors,
        numWarnings: issues.numWarnings,
        numInfos: issues.numInfos,
        numHints: issues.numHints,
        messages: issues.messages.filter((m) => m.severity <= 1),
        info: report.info,
      })
    );
  })
  .catch((err) => {
    console.error(String(err));
    process.exit(2);
  });
