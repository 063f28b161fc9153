// What a lesson's page shows, second by second, in a real browser: the
// training steps, the live check, the basins map, the region estimate and
// the robustness sweep (each with the step of the model it is of), until
// the lesson's analyses have all arrived or CAP_S has passed.
//
//   [LESSON=7] [CAP_S=300] [WORKERS=k] node lesson_timeline.mjs http://127.0.0.1:PORT/
//
// Prints one JSON line per change and a "timeline:" summary line with the
// seconds from the page's load to the first passing check, the first basins
// map, the first region estimate and the first robustness sweep, and to the
// first basins map and region estimate of the solved model (of the passing
// check's step or later: those before are of a model still training).

import { launchChromium, waitForApp } from './chromium.mjs';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

const url = process.argv[2];
const LESSON = Number(process.env.LESSON || 7);
const CAP_S = Number(process.env.CAP_S || 300);
const WORKERS = process.env.WORKERS ? Number(process.env.WORKERS) : null;
if (!url) {
  console.error('usage: [LESSON=7] node lesson_timeline.mjs URL');
  process.exit(2);
}

const work = mkdtempSync(join(tmpdir(), 'nidapbc-timeline-'));
let context;
const first = {
  passed_s: null,
  basin_s: null,
  region_s: null,
  robustness_s: null,
  solved_basin_s: null,
  solved_region_s: null,
};
let passedAt = null;
try {
  context = await launchChromium(join(work, 'profile'));
  const page = context.pages()[0] ?? (await context.newPage());
  const t0 = Date.now();
  await page.goto(`${url}#lesson=${LESSON}`, { waitUntil: 'load' });
  await waitForApp(page, 60_000);
  if (WORKERS !== null) {
    const refused = await page.evaluate((k) => window.wasmBindings.set_workers(k), WORKERS);
    if (refused) throw new Error(`set_workers: ${refused}`);
  }
  let shown = '';
  while ((Date.now() - t0) / 1000 < CAP_S) {
    await page.waitForTimeout(1000);
    const s = JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
    const t = Number(((Date.now() - t0) / 1000).toFixed(1));
    const line = {
      steps: s.steps,
      phase: s.phase,
      check: s.check && { at_step: s.check.at_step, passed: s.check.passed },
      basin: s.basin && { at_step: s.basin.at_step, neural: s.basin.neural_fraction },
      region: s.region && { at_step: s.region.at_step },
      robustness: s.robustness && { at_step: s.robustness.at_step, error: s.robustness.error },
    };
    if (s.check && s.check.passed && first.passed_s === null) {
      first.passed_s = t;
      passedAt = s.check.at_step;
    }
    const solved = (result) => passedAt !== null && result && result.at_step >= passedAt;
    if (solved(s.basin) && first.solved_basin_s === null) first.solved_basin_s = t;
    if (solved(s.region) && first.solved_region_s === null) first.solved_region_s = t;
    if (s.basin && first.basin_s === null) first.basin_s = t;
    if (s.region && first.region_s === null) first.region_s = t;
    if (s.robustness && first.robustness_s === null) first.robustness_s = t;
    const text = JSON.stringify({ ...line, steps: undefined });
    if (text !== shown) {
      console.log(`${t} s: ${JSON.stringify(line)}`);
      shown = text;
    }
    const wantsBasin = s.map_kind === 'Basin';
    const wantsRobustness = s.real_plant !== null;
    if (
      first.passed_s !== null &&
      (!wantsBasin || first.solved_basin_s !== null) &&
      (!wantsRobustness || first.robustness_s !== null) &&
      first.solved_region_s !== null
    ) {
      break;
    }
  }
  console.log(`timeline: ${JSON.stringify({ lesson: LESSON, workers: WORKERS, ...first })}`);
} catch (e) {
  console.log(`timeline: failed to run: ${e}`);
} finally {
  if (context) await context.close();
  rmSync(work, { recursive: true, force: true });
}
