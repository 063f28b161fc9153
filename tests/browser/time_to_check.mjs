// How long the explorer takes, in a real browser, to train a preset (the
// pendulum J1 = 1.0 unless PRESET names another) until `nidapbc check`
// passes on its exported weights.
//
//   NIDAPBC=path/to/nidapbc [PRESET=double_pendulum_j1_neg0.5]
//     [OPTIMIZER=gauss-newton] node time_to_check.mjs http://127.0.0.1:PORT/
//
// Loads the preset, exports the weights as soon as the page's live check
// passes (and every CHECK_EVERY_S seconds of wall time besides) and runs
// the native checker on the file (SPEC §7's verdict: no region estimate,
// no margin); stops at the first pass or after CAP_S. Prints one "time to
// check:" JSON line and exits 0 only if the check passed.

import { launchChromium, waitForApp } from './chromium.mjs';
import { execFileSync } from 'node:child_process';
import { mkdtempSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

const url = process.argv[2];
const checker = process.env.NIDAPBC;
const CHECK_EVERY_S = Number(process.env.CHECK_EVERY_S || 10);
const CAP_S = Number(process.env.CAP_S || 300);
// Which preset, and which optimiser after Adam (empty: the page's default).
const PRESET = process.env.PRESET || 'pendulum_j1_1.0';
const OPTIMIZER = process.env.OPTIMIZER || '';
if (!url || !checker) {
  console.error('usage: NIDAPBC=path/to/nidapbc node time_to_check.mjs URL');
  process.exit(2);
}

const work = mkdtempSync(join(tmpdir(), 'nidapbc-ttc-'));
let context;
let passed = false;
try {
  context = await launchChromium(join(work, 'profile'));
  const page = context.pages()[0] ?? (await context.newPage());
  await page.goto(url, { waitUntil: 'load' });
  await waitForApp(page, 60_000);
  const error = await page.evaluate((name) => window.wasmBindings.load_preset(name), PRESET);
  if (error) throw new Error(`load_preset: ${error}`);
  if (OPTIMIZER) {
    const refused = await page.evaluate((name) => window.wasmBindings.set_optimizer(name), OPTIMIZER);
    if (refused) throw new Error(`set_optimizer: ${refused}`);
  }
  const t0 = Date.now();
  const weights = join(work, 'weights.json');
  let last = {};
  let checks = 0;
  let fpsSum = 0;
  let nextExportS = CHECK_EVERY_S;
  let triedLivePass = null;
  while ((Date.now() - t0) / 1000 < CAP_S) {
    await page.waitForTimeout(250);
    const status = JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
    const livePass = status.check?.passed === true ? status.check.at_step : null;
    const wallS = (Date.now() - t0) / 1000;
    if ((livePass === null || livePass === triedLivePass) && wallS < nextExportS) continue;
    triedLivePass = livePass;
    nextExportS = wallS + CHECK_EVERY_S;
    writeFileSync(weights, await page.evaluate(() => window.wasmBindings.export_weights()));
    checks += 1;
    fpsSum += status.fps;
    let verdict = '';
    try {
      verdict = execFileSync(checker, ['check', '--no-region', '--no-margin', '--weights', weights], {
        encoding: 'utf8',
      });
      passed = true;
    } catch (e) {
      verdict = String(e.stdout || e.message);
    }
    last = {
      preset: PRESET,
      optimizer: OPTIMIZER || 'default',
      wall_s: Number(((Date.now() - t0) / 1000).toFixed(1)),
      training_s: Number(status.elapsed_s.toFixed(2)),
      steps: status.steps,
      phase: status.phase,
      live_check_passed_at_step: livePass,
      fps: Number(status.fps.toFixed(1)),
      matching: (verdict.match(/matching[^\n]*/) || [''])[0].trim(),
      failing: verdict.split('\n').filter((l) => l.startsWith('FAIL')).map((l) => l.slice(0, 120)),
    };
    console.log(`check ${checks}: ${passed ? 'PASSED' : 'not yet'} ${JSON.stringify(last)}`);
    if (passed) break;
  }
  console.log(
    `time to check: ${JSON.stringify({ passed, ...last, mean_fps: Number((fpsSum / Math.max(1, checks)).toFixed(1)) })}`,
  );
} catch (e) {
  console.log(`time to check: failed to run: ${e}`);
} finally {
  if (context) await context.close();
  rmSync(work, { recursive: true, force: true });
}
process.exit(passed ? 0 : 1);
