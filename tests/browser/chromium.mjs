// Shared by the browser tests: headless Debian Chromium with the flags
// that make eframe's WebGL2 render through SwiftShader, and the wait for
// the explorer to answer status().
//
// BROWSER_GL=llvmpipe instead opens a windowed Chromium on $DISPLAY (e.g.
// Xvfb) whose WebGL goes through ANGLE to desktop GL, Mesa's llvmpipe here:
// a faster software rasteriser, closer to what a GPU browser does.

import { chromium } from 'playwright-core';

const COMMON_ARGS = [
  '--no-sandbox',
  '--disable-quic',
  '--no-first-run',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
];

export function launchChromium(userDataDir) {
  const llvmpipe = process.env.BROWSER_GL === 'llvmpipe';
  return chromium.launchPersistentContext(userDataDir, {
    executablePath: '/usr/bin/chromium',
    headless: !llvmpipe,
    viewport: { width: 1440, height: 900 },
    args: llvmpipe
      ? [...COMMON_ARGS, '--use-gl=angle', '--use-angle=gl', '--ignore-gpu-blocklist']
      : ['--headless', '--disable-gpu', ...COMMON_ARGS],
  });
}

/// Resolves once the app answers status() with a running trainer.
export function waitForApp(page, timeoutMs) {
  return page.waitForFunction(
    () => {
      try {
        return typeof JSON.parse(window.wasmBindings.status()).steps === 'number';
      } catch {
        return false;
      }
    },
    null,
    { timeout: timeoutMs, polling: 100 },
  );
}
