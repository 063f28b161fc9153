// A warm re-solve in a real browser, second by second: imports a trained
// weights file, waits for its passing live check, moves the design by
// script (set_design), and logs the steps, the live check and the map
// (with the step of the model each is of) until the new design's check
// passes or CAP_S has passed.
//
//   IMPORT=d1.json CHANGE='{"j1": 0.8}' [CAP_S=240] node change_timeline.mjs http://127.0.0.1:PORT/
//
// Prints one JSON line per change of what the page shows and a
// "change timeline:" line with the import's check and the change's
// solved_after_change_s.

import { launchChromium, waitForApp } from './chromium.mjs';
import { mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

const url = process.argv[2];
const file = process.env.IMPORT;
const change = process.env.CHANGE || '{"j1": 0.8}';
const CAP_S = Number(process.env.CAP_S || 240);
if (!url || !file) {
  console.error('usage: IMPORT=weights.json [CHANGE=json] node change_timeline.mjs URL');
  process.exit(2);
}

const work = mkdtempSync(join(tmpdir(), 'nidapbc-change-'));
let context;
const result = { imported_check_s: null, solved_after_change_s: null };
try {
  context = await launchChromium(join(work, 'profile'));
  const page = context.pages()[0] ?? (await context.newPage());
  await page.goto(url, { waitUntil: 'load' });
  await waitForApp(page, 60_000);
  const text = readFileSync(file, 'utf8');
  const refused = await page.evaluate((t) => window.wasmBindings.import_weights(t), text);
  if (refused) throw new Error(`import_weights: ${refused}`);
  await page.evaluate(() => window.wasmBindings.set_training(true));
  const system = JSON.parse(text).system.name;
  const t0 = Date.now();
  let shown = '';
  let changedAt = null;
  while ((Date.now() - t0) / 1000 < CAP_S) {
    await page.waitForTimeout(500);
    const s = JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
    const t = Number(((Date.now() - t0) / 1000).toFixed(1));
    const line = {
      steps: s.steps,
      phase: s.phase,
      check: s.check && { at_step: s.check.at_step, passed: s.check.passed },
      solved_after_change_s: s.solved_after_change_s,
    };
    const text = JSON.stringify({ ...line, steps: undefined });
    if (text !== shown) {
      console.log(`${t} s: ${JSON.stringify(line)}`);
      shown = text;
    }
    if (changedAt === null && s.trained_system === system && s.check?.passed === true) {
      result.imported_check_s = t;
      const error = await page.evaluate((c) => window.wasmBindings.set_design(c), change);
      if (error) throw new Error(`set_design: ${error}`);
      changedAt = JSON.parse(await page.evaluate(() => window.wasmBindings.status())).design_changed_at_s;
      console.log(`${t} s: set_design(${change})`);
    } else if (changedAt !== null && s.design_changed_at_s === changedAt && s.solved_after_change_s !== null) {
      result.solved_after_change_s = s.solved_after_change_s;
      break;
    }
  }
  console.log(`change timeline: ${JSON.stringify({ change, ...result })}`);
} catch (e) {
  console.log(`change timeline: failed to run: ${e}`);
} finally {
  if (context) await context.close();
  rmSync(work, { recursive: true, force: true });
}
