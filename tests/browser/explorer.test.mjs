// Headless-Chromium test of the explorer served from dist/.
//
//   node explorer.test.mjs http://127.0.0.1:PORT/ [screenshot.png]
//
// Checks that the canvas draws (not a blank page) and, through
// window.wasmBindings.status(), that training advances and the total loss
// falls within a bounded time. Prints the measurements (start-up time, fps
// while training, steps/s) and a closing "N passed, N failed" line.

import { launchChromium, waitForApp } from './chromium.mjs';
import { mkdirSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { inflateSync } from 'node:zlib';

const url = process.argv[2];
const screenshotPath = process.argv[3];
const TRAIN_SECONDS = Number(process.env.TRAIN_SECONDS || 20);
const START_TIMEOUT_MS = 60_000;

if (!url) {
  console.error('usage: node explorer.test.mjs URL [screenshot.png]');
  process.exit(2);
}

const results = [];
function check(name, ok, detail = '') {
  results.push({ name, ok });
  console.log(`${ok ? 'PASS' : 'FAIL'} ${name}${detail ? `: ${detail}` : ''}`);
}

/// Fraction of non-zero bytes in a PNG's decoded (filtered) scanlines: a
/// uniform image filters to almost all zeros.
function pngBusyFraction(png) {
  let offset = 8;
  const idat = [];
  while (offset < png.length) {
    const length = png.readUInt32BE(offset);
    const type = png.toString('ascii', offset + 4, offset + 8);
    if (type === 'IDAT') idat.push(png.subarray(offset + 8, offset + 8 + length));
    offset += 12 + length;
  }
  const raw = inflateSync(Buffer.concat(idat));
  let busy = 0;
  for (const byte of raw) if (byte !== 0) busy += 1;
  return busy / raw.length;
}

const userDataDir = mkdtempSync(join(tmpdir(), 'nidapbc-chromium-'));
let context;
try {
  context = await launchChromium(userDataDir);
  const page = context.pages()[0] ?? (await context.newPage());
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => {
    if (m.type() === 'error') errors.push(m.text());
  });

  const t0 = Date.now();
  await page.goto(url, { waitUntil: 'load' });
  // Start-up: until the app answers status() with a running trainer.
  await waitForApp(page, START_TIMEOUT_MS);
  const startupMs = Date.now() - t0;
  const webglRenderer = await page.evaluate(() => {
    const gl = document.createElement('canvas').getContext('webgl2');
    const info = gl?.getExtension('WEBGL_debug_renderer_info');
    return info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : 'unknown';
  });
  console.log(`WebGL renderer: ${webglRenderer}`);
  const status = async () => JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
  const first = await status();
  check('the app starts and status() answers', true, `${startupMs} ms to first status`);
  for (const key of ['steps', 'elapsed_s', 'fps', 'system', 'design', 'loss']) {
    check(`status() has ${key}`, key in first);
  }
  for (const key of ['damping', 'harmonic', 'eq', 'lyap', 'matching', 'comp', 'total']) {
    check(`status().loss has ${key}`, typeof first.loss?.[key] === 'number');
  }

  // Let it train, sampling fps and steps/s.
  const samples = [];
  for (let s = 0; s < TRAIN_SECONDS; s += 1) {
    await page.waitForTimeout(1000);
    samples.push(await status());
  }
  const last = samples[samples.length - 1];
  const wallS = TRAIN_SECONDS;
  check('training advances', last.steps > first.steps + 20, `${first.steps} -> ${last.steps} steps`);
  check(
    'the total loss falls',
    last.loss.total < 0.5 * first.loss.total,
    `${first.loss.total.toExponential(3)} -> ${last.loss.total.toExponential(3)}`,
  );
  const fpsSamples = samples.slice(2).map((s) => s.fps);
  const fps = fpsSamples.reduce((a, b) => a + b, 0) / Math.max(1, fpsSamples.length);
  const stepsPerS = (last.steps - samples[1].steps) / (wallS - 2);
  // Headless Chromium rasterises WebGL in software (SwiftShader): the frame
  // rate here is far below a real browser's, so only require that frames come.
  check('frames keep coming while training', fps > 2, `${fps.toFixed(1)} fps`);

  // Frame rate with training paused: what drawing alone costs.
  await page.evaluate(() => window.wasmBindings.set_training(false));
  await page.waitForTimeout(3000);
  const idle = await status();
  console.log(`fps with training paused: ${idle.fps.toFixed(1)}; frame_ms ${JSON.stringify(idle.frame_ms)}`);
  await page.evaluate(() => window.wasmBindings.set_training(true));

  const png = await page.screenshot();
  const busy = pngBusyFraction(png);
  check('the canvas draws (not blank)', busy > 0.02, `${(100 * busy).toFixed(1)}% busy bytes`);
  if (screenshotPath) {
    writeFileSync(screenshotPath, png);
    console.log(`screenshot: ${screenshotPath}`);
  }

  // "Record" (web/record.js): a second of the canvas's top-left corner
  // as WebM, not downloaded; it holds video frames, not an empty file.
  const recordError = await page.evaluate(() => window.nidapbcRecorder.start(0, 0, 320, 200, 30));
  await page.waitForTimeout(1500);
  const recorded = await page.evaluate(() => window.nidapbcRecorder.stop(false));
  check(
    'Record makes a WebM of the animation',
    recordError === '' && recorded.size > 1000 && recorded.type === 'video/webm',
    `${recordError} ${JSON.stringify(recorded)}`,
  );

  // export_weights() gives a weights file; load_preset() switches.
  const exported = JSON.parse(await page.evaluate(() => window.wasmBindings.export_weights()));
  check('export_weights() returns a neural-ida-pbc file', exported.format === 'neural-ida-pbc');
  const presetError = await page.evaluate(() => window.wasmBindings.load_preset('pendulum_j1_1.0'));
  // The page shows the last model until the trainer has rebuilt.
  await page
    .waitForFunction((steps) => JSON.parse(window.wasmBindings.status()).steps < steps, last.steps, {
      timeout: 20_000,
    })
    .catch(() => {});
  const afterPreset = await status();
  check(
    'load_preset() applies a preset and restarts training',
    presetError === '' && afterPreset.j1[0][0] === 1 && afterPreset.steps < last.steps,
    presetError,
  );
  const unknown = await page.evaluate(() => window.wasmBindings.load_preset('nope'));
  check('load_preset() refuses an unknown name with a message', unknown.includes('unknown preset'));
  // The step and Gauss–Newton benchmarks of `nidapbc bench`, in wasm
  // (numbers reported, not asserted).
  const allBenchRows = (await page.evaluate(() => window.wasmBindings.bench()))
    .split('\n')
    .filter((line) => line.length > 0)
    .map((line) => JSON.parse(line));
  const benchRows = allBenchRows.filter((r) => r.bench === 'step');
  const gnRows = allBenchRows.filter((r) => r.bench === 'gauss_newton');
  check(
    'bench() runs the step and Gauss–Newton benchmarks in the browser',
    benchRows.length === 4 &&
      gnRows.length === 6 &&
      allBenchRows.every((r) => r.ms_per_step > 0),
    allBenchRows
      .map((r) => `${r.system} ${r.case ?? `N=${r.points}`}: ${r.ms_per_step.toFixed(2)} ms`)
      .join(', '),
  );

  // Training runs in Web Workers, and the result does not depend on where
  // or on how many: the same preset, seed and steps in one worker, in two
  // (the trainer and a helper sharing each step's points) and on the
  // page's main thread give byte-identical weights files.
  check(
    'training runs in a Web Worker',
    last.training_on === 'worker' && last.workers >= 1,
    `training_on ${last.training_on}, workers ${last.workers}`,
  );
  const DETERMINISM_STEPS = 150;
  async function trainedFile(workers) {
    const refused = await page.evaluate((k) => window.wasmBindings.set_workers(k), workers);
    if (refused) throw new Error(`set_workers(${workers}): ${refused}`);
    await page.evaluate(() => window.wasmBindings.load_preset('pendulum_j1_1.0', false));
    const t = Date.now();
    const done = JSON.parse(
      await page.evaluate((n) => window.wasmBindings.train_steps(n), DETERMINISM_STEPS),
    );
    const ms = Date.now() - t;
    const text = await page.evaluate(() => window.wasmBindings.export_weights());
    return { text, ms, steps: done.steps, place: done.training_on, workers: done.workers };
  }
  const inWorker = await trainedFile(1);
  const inTwo = await trainedFile(2);
  const onMain = await trainedFile(0);
  check(
    `train_steps(${DETERMINISM_STEPS}) runs exactly that many steps, in 1 and 2 workers and on the main thread`,
    [inWorker, inTwo, onMain].every((r) => r.steps === DETERMINISM_STEPS) &&
      inWorker.place === 'worker' && inWorker.workers === 1 &&
      inTwo.place === 'worker' && inTwo.workers === 2 && onMain.place === 'main thread',
    `1 worker ${inWorker.ms} ms, 2 workers ${inTwo.ms} ms (${(inWorker.ms / inTwo.ms).toFixed(2)}x), main thread ${onMain.ms} ms`,
  );
  check(
    'the weights are byte-identical for 1 worker, 2 workers and the main thread',
    inWorker.text.length > 1000 && inWorker.text === inTwo.text && inWorker.text === onMain.text,
    `${inWorker.text.length}, ${inTwo.text.length} and ${onMain.text.length} bytes`,
  );

  // Live design, measured where it happens: a solved model, then a slider
  // moved by script (set_design), until the live check of the new design
  // passes (status().solved_after_change_s).
  async function resolveAfterChange(change, timeoutMs) {
    const before = JSON.parse(await page.evaluate(() => window.wasmBindings.status())).design_changed_at_s;
    const refused = await page.evaluate((c) => window.wasmBindings.set_design(c), change);
    if (refused) return { refused, seconds: null };
    const t = Date.now();
    try {
      // This change's solve: an earlier change's time does not count.
      await page.waitForFunction(
        (earlier) => {
          const s = JSON.parse(window.wasmBindings.status());
          return s.design_changed_at_s !== null && s.design_changed_at_s !== earlier &&
            s.solved_after_change_s !== null;
        },
        before,
        { timeout: timeoutMs, polling: 100 },
      );
    } catch {
      return { refused: '', seconds: null, waited_s: (Date.now() - t) / 1000 };
    }
    const s = JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
    return { refused: '', seconds: s.solved_after_change_s, changed_at_s: s.design_changed_at_s };
  }
  // A passing check of `system` (a check still on screen from the plant
  // before an import does not count).
  async function waitForPassingCheck(timeoutMs, system = null) {
    const t = Date.now();
    await page.waitForFunction(
      (wanted) => {
        const s = JSON.parse(window.wasmBindings.status());
        return (wanted === null || s.trained_system === wanted) && s.check?.passed === true;
      },
      system,
      { timeout: timeoutMs, polling: 200 },
    );
    return (Date.now() - t) / 1000;
  }
  // One worker (the page's own choice on this 2-core machine).
  await page.evaluate(() => window.wasmBindings.set_workers(1));
  await page.evaluate(() => window.wasmBindings.load_preset('pendulum_j1_1.0', true));
  const pendulumColdS = await waitForPassingCheck(120_000).catch(() => null);
  const pendulumChange = await resolveAfterChange('{"j1": 0.8}', 60_000);
  check(
    'set_design re-solves the pendulum (J1 1.0 → 0.8) to a passing live check',
    pendulumChange.refused === '' && pendulumChange.seconds !== null,
    `cold ${pendulumColdS} s to the first pass, then ${JSON.stringify(pendulumChange)}`,
  );
  const refusedDesign = await page.evaluate(() => window.wasmBindings.set_design('{"jay": 1}'));
  check('set_design refuses an unknown key with a message', refusedDesign.includes('jay'), refusedDesign);
  let doubleChange = { refused: 'no file', seconds: null };
  let doubleImportS = null;
  if (process.env.DOUBLE_FILE) {
    const text = readFileSync(process.env.DOUBLE_FILE, 'utf8');
    const imported = await page.evaluate((t) => window.wasmBindings.import_weights(t), text);
    await page.evaluate(() => window.wasmBindings.set_training(true));
    doubleImportS = await waitForPassingCheck(240_000, 'double_pendulum').catch(() => null);
    doubleChange = imported === '' ? await resolveAfterChange('{"j1": 0.8}', 240_000) : { refused: imported, seconds: null };
  }
  check(
    'set_design re-solves the imported double pendulum (J1 diag(1.0) → diag(0.8)) to a passing live check',
    doubleChange.refused === '' && doubleChange.seconds !== null,
    `imported model checked after ${doubleImportS} s, then ${JSON.stringify(doubleChange)}`,
  );

  // A worker that dies: the page says so, starts a new one from the last
  // model, and the model on screen stays exportable throughout.
  const back = await page.evaluate(() => window.wasmBindings.set_workers(1));
  await page.waitForFunction(() => JSON.parse(window.wasmBindings.status()).training_on === 'worker', null, { timeout: 30_000 });
  await page.evaluate(() => window.wasmBindings.train_steps(20));
  const withoutRecord = (text) => {
    const file = JSON.parse(text);
    delete file.training;
    return JSON.stringify(file);
  };
  const beforeKill = await page.evaluate(() => window.wasmBindings.export_weights());
  const workers = page.workers();
  let killed = false;
  if (workers.length > 0) {
    // close() from inside: no error event reaches the page, only silence.
    await Promise.race([
      workers[0].evaluate(() => self.close()).catch(() => {}),
      new Promise((resolve) => setTimeout(resolve, 2000)),
    ]);
    killed = true;
  }
  const duringOutage = await page.evaluate(() => window.wasmBindings.export_weights());
  let restartNotice = '';
  try {
    await page.waitForFunction(
      () => JSON.parse(window.wasmBindings.status()).notices.some((n) => n.includes('stopped')),
      null,
      { timeout: 30_000, polling: 200 },
    );
    restartNotice = JSON.parse(await page.evaluate(() => window.wasmBindings.status())).notices.find((n) => n.includes('stopped'));
  } catch {
    restartNotice = '';
  }
  check('a killed worker is reported', back === '' && killed && restartNotice !== '', restartNotice);
  check(
    'export_weights() returns the last model while the worker is dead and after the restart',
    duringOutage === beforeKill &&
      withoutRecord(await page.evaluate(() => window.wasmBindings.export_weights())) === withoutRecord(beforeKill),
  );
  // train_steps(n) resolves once the new worker has run exactly n more
  // steps (Gauss-Newton iterations of the solved double pendulum, about a
  // second each in wasm): proof that it trains, whatever step count the
  // restart began from (the last model the page holds, which may be older
  // than the dead worker's last progress report).
  const tRestart = Date.now();
  const restarted = await Promise.race([
    page.evaluate(() => window.wasmBindings.train_steps(3)).then((s) => JSON.parse(s)),
    new Promise((resolve) => setTimeout(() => resolve(null), 90_000)),
  ]).catch((e) => ({ error: String(e) }));
  check(
    'the new worker trains on',
    restarted !== null && restarted.training_on === 'worker' && typeof restarted.steps === 'number',
    `3 steps in ${((Date.now() - tRestart) / 1000).toFixed(1)} s: ${JSON.stringify(restarted && { steps: restarted.steps, training_on: restarted.training_on, error: restarted.error })}`,
  );

  // Lesson 7 (a link): the basins map and the region estimate of the solved
  // model (of the passing check's step or later), computed in the worker,
  // reach the page.
  const tLesson = Date.now();
  // (A hash-only change would not reload the page.)
  await page.goto('about:blank');
  await page.goto(`${url}#lesson=7`, { waitUntil: 'load' });
  await waitForApp(page, START_TIMEOUT_MS);
  let reach = null;
  try {
    await page.waitForFunction(
      () => {
        const s = JSON.parse(window.wasmBindings.status());
        const solved = (r) => r !== null && s.check?.passed === true && r.at_step >= s.check.at_step;
        return solved(s.basin) && solved(s.region);
      },
      null,
      { timeout: 420_000, polling: 500 },
    );
    reach = JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
  } catch {
    reach = JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
  }
  const reachS = (Date.now() - tLesson) / 1000;
  check(
    'lesson 7 shows the basins and the region estimate of the solved model (computed in the worker)',
    reach.map_kind === 'Basin' &&
      reach.check?.passed === true &&
      reach.basin !== null &&
      reach.basin.at_step >= reach.check.at_step &&
      reach.basin.neural_fraction > 0.5 &&
      reach.basin.cells > 100 &&
      reach.basin.baseline_fraction > 0.5 &&
      reach.region !== null &&
      reach.region.at_step >= reach.check.at_step &&
      reach.region.baseline.limited_by === 'boundary' &&
      reach.region.neural.volume_fraction > 0,
    `${reachS.toFixed(1)} s: ${JSON.stringify({ check_at_step: reach.check?.at_step, basin: reach.basin, region: reach.region })}`,
  );
  // Lesson 10 (a link): the closed loop on a real plant, and the
  // robustness sweep of its loop, computed in the worker once the live
  // check passes, while training goes on. The page's main-thread CPU per
  // frame with the real plant on, then off (set_real_plant).
  const tReal = Date.now();
  await page.goto('about:blank');
  await page.goto(`${url}#lesson=10`, { waitUntil: 'load' });
  await waitForApp(page, START_TIMEOUT_MS);
  let real = null;
  try {
    await page.waitForFunction(
      () => JSON.parse(window.wasmBindings.status()).robustness !== null,
      null,
      { timeout: 300_000, polling: 500 },
    );
  } catch {
    // Reported below with what the status says.
  }
  real = JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
  const realS = (Date.now() - tReal) / 1000;
  check(
    'lesson 10 runs on a real plant and its robustness sweep arrives (the phase says whether training still went on)',
    real.real_plant !== null &&
      real.real_plant.delta === 0.05 &&
      Array.isArray(real.real_plant.factors) &&
      real.real_plant.factors.length === 3 &&
      real.robustness !== null &&
      !real.robustness.error &&
      real.robustness.points.length === 6 &&
      real.robustness.points[0].delta === 0 &&
      real.robustness.neural_margin !== null,
    `${realS.toFixed(1)} s: ${JSON.stringify({ real_plant: real.real_plant, robustness: real.robustness, phase: real.phase })}`,
  );
  const cpuOver = async (ms) => {
    const values = [];
    const end = Date.now() + ms;
    while (Date.now() < end) {
      await page.waitForTimeout(250);
      values.push(JSON.parse(await page.evaluate(() => window.wasmBindings.status())).main_thread_cpu_ms);
    }
    values.sort((a, b) => a - b);
    return Number(values[Math.floor(values.length / 2)].toFixed(2));
  };
  const realOnCpu = await cpuOver(6000);
  const refusedReal = await page.evaluate(() => window.wasmBindings.set_real_plant('{"mass": 2}'));
  const offReal = await page.evaluate(() => window.wasmBindings.set_real_plant('null'));
  const realOffCpu = await cpuOver(6000);
  const afterOff = JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
  check(
    'set_real_plant refuses an unknown key and switches the real plant off',
    refusedReal.includes("'mass'") && offReal === '' && afterOff.real_plant === null,
    `refused: ${refusedReal}; main-thread CPU per frame (median) ${realOnCpu} ms with the real plant, ${realOffCpu} ms without`,
  );
  // A plant typed into the plant editor (lesson 8's pendulum on a torsion
  // spring, from the pendulum's fields): a typo is shown with its column,
  // the fixed plant is used and trains in the worker to a passing check.
  const tPlant = Date.now();
  const plantEdits = [];
  for (const [key, text] of [
    ['name', 'Spring pendulum'],
    ['parameters.k', '3'],
    ['energy.potential', 'm*g*l*(1 - cos(q)) + k/2*(q - q_rest)^2'],
  ]) {
    plantEdits.push(await page.evaluate(([k, t]) => window.wasmBindings.edit_plant(k, t), [key, text]));
  }
  check(
    'the plant editor shows a typo with its key and column',
    plantEdits[2].includes('energy.potential, column 31') && plantEdits[2].includes('q_rest'),
    plantEdits[2],
  );
  const fixedPlant = await page.evaluate(() =>
    window.wasmBindings.edit_plant('energy.potential', 'm*g*l*(1 - cos(q)) + k/2*(q - pi/4)^2'),
  );
  const usedPlant = await page.evaluate(() => window.wasmBindings.use_edited_plant());
  await page.evaluate(() => window.wasmBindings.set_training(true));
  let typedPlant = null;
  try {
    await page.waitForFunction(
      () => {
        const s = JSON.parse(window.wasmBindings.status());
        return s.system === 'file' && s.trained_system === 'file' && s.plant === 'Spring pendulum' &&
          s.check?.passed === true;
      },
      null,
      { timeout: 300_000, polling: 250 },
    );
  } catch {
    // Reported below.
  }
  typedPlant = JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
  const typedPlantS = (Date.now() - tPlant) / 1000;
  check(
    'a plant typed in the plant editor trains in the worker to a passing check',
    fixedPlant === '' &&
      usedPlant === '' &&
      typedPlant.system === 'file' &&
      typedPlant.training_on === 'worker' &&
      typedPlant.check?.passed === true,
    `${typedPlantS.toFixed(1)} s from the first keystroke: fixed '${fixedPlant}', used '${usedPlant}', ${JSON.stringify({ plant: typedPlant.plant, steps: typedPlant.steps, check: typedPlant.check })}`,
  );

  // The inertia-wheel pendulum (docs/METHOD.md §9) from a link: trained in its own
  // worker, it reaches a passed solved check; the time from the page load
  // to the pass is reported (the issue's target: 60 s).
  const tWheel = Date.now();
  await page.goto('about:blank');
  await page.goto(`${url}#system=inertia-wheel`, { waitUntil: 'load' });
  await waitForApp(page, START_TIMEOUT_MS);
  let wheel = null;
  const wheelSamples = [];
  try {
    await page.waitForFunction(
      () => {
        const s = JSON.parse(window.wasmBindings.status());
        window.__wheelCpu = (window.__wheelCpu || []).concat([s.main_thread_cpu_ms]);
        return s.under !== null && s.under.check_passed !== null;
      },
      null,
      { timeout: 180_000, polling: 250 },
    );
  } catch {
    // Reported below with what the status says.
  }
  wheel = JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
  wheelSamples.push(...(await page.evaluate(() => window.__wheelCpu || [])).filter((v) => typeof v === 'number'));
  const wheelS = (Date.now() - tWheel) / 1000;
  check(
    'the inertia-wheel preset trains in its worker to a passed check',
    wheel.under !== null &&
      wheel.under.plant === 'Inertia-wheel pendulum' &&
      wheel.under.training_on === 'worker' &&
      wheel.under.check_passed === true,
    `${wheelS.toFixed(1)} s from the link: ${JSON.stringify(wheel.under)}`,
  );
  // What the page animates is what its check judged: after the pass the
  // neural wheel is the checked model, swinging back towards q* = 0 (the
  // defect it replaced spun q1 to 400 rad beside "Check passed").
  let wheelAnimation = null;
  try {
    await page.waitForFunction(
      () => {
        const a = JSON.parse(window.wasmBindings.status()).under?.animation;
        return a && a.checked && a.t_s >= 20;
      },
      null,
      { timeout: 90_000, polling: 250 },
    );
  } catch {
    // Reported below.
  }
  wheelAnimation = JSON.parse(await page.evaluate(() => window.wasmBindings.status())).under?.animation ?? null;
  const [q1, q2] = wheelAnimation?.neural_x ?? [NaN, NaN];
  check(
    'the animated wheel is the checked model and stays in the domain',
    wheelAnimation !== null &&
      wheelAnimation.checked === true &&
      Math.abs(q1) <= Math.PI &&
      Math.abs(q2) <= 30,
    JSON.stringify(wheelAnimation),
  );
  const sortedCpu = [...wheelSamples].sort((a, b) => a - b);
  const wheelCpu = sortedCpu.length
    ? {
        median: sortedCpu[Math.floor(sortedCpu.length / 2)],
        max: sortedCpu[sortedCpu.length - 1],
        samples: sortedCpu.length,
        // In time order, rounded: where the slow frames fall.
        series: wheelSamples.map((v) => Math.round(v * 10) / 10),
      }
    : null;

  // One layout for every width: side by side on a laptop or a projector,
  // stacked on a phone; each drawn (not blank) and saved when asked.
  const layouts = {};
  for (const [width, height, expected] of [
    [1440, 900, 'side_by_side'],
    [1280, 720, 'side_by_side'],
    [390, 844, 'stacked'],
  ]) {
    await page.setViewportSize({ width, height });
    // A few frames at the new size (the app repaints every frame).
    await page.waitForTimeout(1500);
    const shot = await page.screenshot();
    const shown = JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
    const layout = shown.layout;
    const shotBusy = pngBusyFraction(shot);
    layouts[`${width}x${height}`] = {
      layout,
      busy: Number(shotBusy.toFixed(3)),
      columns: shown.column_widths,
    };
    check(
      `at ${width}×${height} the layout is ${expected} and draws`,
      layout === expected && shotBusy > 0.02,
      `${layout}, ${(100 * shotBusy).toFixed(1)}% busy bytes`,
    );
    if (expected === 'side_by_side') {
      // The check's column keeps the layout's width (it shrank to its
      // widest word, about 110 px, and wrapped each report line).
      // column_widths: [controls, check], points.
      const checkWidth = shown.column_widths ? shown.column_widths[1] : 0;
      check(
        `at ${width}×${height} the check's column is wide enough to read`,
        checkWidth >= 300,
        `${Math.round(checkWidth)} px`,
      );
    }
    if (process.env.SCREENSHOT_DIR) {
      mkdirSync(process.env.SCREENSHOT_DIR, { recursive: true });
      const file = join(process.env.SCREENSHOT_DIR, `explorer-${width}x${height}.png`);
      writeFileSync(file, shot);
      console.log(`screenshot: ${file}`);
    }
  }

  // The cart-pole (docs/METHOD.md §11) from its link: V_d learned beside
  // the file's exact M_d, J2 in its worker, to a passed check whose report
  // shows the LQR beside the known solution (the issue's target: 5 min).
  const tCart = Date.now();
  await page.setViewportSize({ width: 1440, height: 900 });
  await page.goto('about:blank');
  await page.goto(`${url}#system=cart-pole`, { waitUntil: 'load' });
  await waitForApp(page, START_TIMEOUT_MS);
  try {
    await page.waitForFunction(
      () => {
        const s = JSON.parse(window.wasmBindings.status());
        return s.under !== null && s.under.check_passed !== null;
      },
      null,
      { timeout: 300_000, polling: 500 },
    );
  } catch {
    // Reported below with what the status says.
  }
  const cart = JSON.parse(await page.evaluate(() => window.wasmBindings.status()));
  const cartS = (Date.now() - tCart) / 1000;
  check(
    'the cart-pole preset trains in its worker to a passed check',
    cart.under !== null &&
      cart.under.plant === 'Cart-pole' &&
      cart.under.training_on === 'worker' &&
      cart.under.check_passed === true,
    `${cartS.toFixed(1)} s from the link: ${JSON.stringify(cart.under)}`,
  );

  check('no page errors', errors.length === 0, errors.slice(0, 3).join(' | '));

  const measurements = {
    startup_ms: startupMs,
    fps_while_training: Number(fps.toFixed(1)),
    steps_per_s: Number(stepsPerS.toFixed(1)),
    steps_after_s: { seconds: wallS, steps: last.steps },
    frame_ms: last.frame_ms,
    // Steps of the models the live solved check finished on while training.
    live_checks_at_steps: [...new Set(samples.map((s) => s.check?.at_step).filter((v) => v !== undefined))],
    loss_total: { first: first.loss.total, last: last.loss.total },
    train_steps_ms: { steps: DETERMINISM_STEPS, one_worker: inWorker.ms, two_workers: inTwo.ms, main_thread: onMain.ms },
    main_thread_cpu_ms: { training: last.main_thread_cpu_ms, paused: idle.main_thread_cpu_ms },
    fps_paused: Number(idle.fps.toFixed(1)),
    typed_plant_to_pass_s: typedPlantS,
    lesson_7_basin_and_region_s: Number(reachS.toFixed(1)),
    lesson_10_robustness_s: Number(realS.toFixed(1)),
    real_plant_main_thread_cpu_ms: { on: realOnCpu, off: realOffCpu },
    inertia_wheel_pass_s_from_link: Number(wheelS.toFixed(1)),
    inertia_wheel_seconds_to_pass: wheel?.under?.seconds_to_pass ?? null,
    inertia_wheel_main_thread_cpu_ms: wheelCpu,
    inertia_wheel_animation: wheelAnimation,
    cart_pole_pass_s_from_link: Number(cartS.toFixed(1)),
    cart_pole_seconds_to_pass: cart?.under?.seconds_to_pass ?? null,
    layouts,
    live_design: {
      pendulum_cold_to_pass_s: pendulumColdS,
      pendulum_change_s: pendulumChange.seconds,
      double_imported_to_pass_s: doubleImportS,
      double_change_s: doubleChange.seconds,
    },
    wasm_step_ms: Object.fromEntries(benchRows.map((r) => [`${r.system}_${r.points}`, r.ms_per_step])),
    wasm_gauss_newton_ms: Object.fromEntries(gnRows.map((r) => [`${r.system} ${r.case}`, r.ms_per_step])),
  };
  console.log(`measurements: ${JSON.stringify(measurements)}`);
} catch (e) {
  check('browser test ran to the end', false, String(e));
} finally {
  if (context) await context.close();
  rmSync(userDataDir, { recursive: true, force: true });
}

const failed = results.filter((r) => !r.ok).length;
console.log(`${results.length - failed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
