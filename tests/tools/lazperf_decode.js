// The independent LAZ oracle for tests and benchmarks: decodes a LAZ file with laz-perf (the
// WASM build of the laz-perf library, npm laz-perf@0.0.7) and writes its raw point records.
// usage: LAZPERF_DIR=<npm prefix> node lazperf_decode.js in.laz out.bin
// prints "<points> <record length> <point format> <decode ms>"
'use strict';
const fs = require('fs');
const path = require('path');

const dir = process.env.LAZPERF_DIR;
const lp = require(dir ? path.join(dir, 'node_modules', 'laz-perf') : 'laz-perf');

(async () => {
  const [input, output] = process.argv.slice(2);
  const bytes = fs.readFileSync(input);
  const m = await lp.createLazPerf();
  const ptr = m._malloc(bytes.length);
  m.HEAPU8.set(bytes, ptr);
  const start = process.hrtime.bigint();
  const laz = new m.LASZip();
  laz.open(ptr, bytes.length);
  const n = laz.getCount(), rl = laz.getPointLength(), pf = laz.getPointFormat();
  const rec = m._malloc(rl);
  const out = output ? Buffer.alloc(n * rl) : null;
  for (let i = 0; i < n; ++i) {
    laz.getPoint(rec);
    if (out) out.set(m.HEAPU8.subarray(rec, rec + rl), i * rl);
  }
  const ms = Number(process.hrtime.bigint() - start) / 1e6;
  if (out) fs.writeFileSync(output, out);
  console.log(n, rl, pf, ms.toFixed(1));
})().catch((e) => {
  console.error(String(e));
  process.exit(1);
});
