// Shared by the browser tests: headless Debian Chromium with the flags
// that make eframe's WebGL2 render through SwiftShader, and the wait for
// the explorer to answer status().

import { chromium } from 'playwright-core';

export function launchChromium(userDataDir) {
  return chromium.launchPersistentContext(userDataDir, {
    executablePath: '/usr/bin/chromium',
    headless: true,
    viewport: { width: 1440, height: 900 },
    args: [
      '--headless',
      '--no-sandbox',
      '--disable-gpu',
      '--disable-quic',
      '--no-first-run',
      '--disable-background-networking',
      '--disable-component-update',
      '--disable-sync',
    ],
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
