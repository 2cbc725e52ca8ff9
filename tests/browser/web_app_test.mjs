// The web app in a real browser: playwright-core drives Debian's chromium (headless) against
// the real `portrait3d serve` and the real pipeline (fast preset, reduced through the page's
// ?iterations=&view_size=&texture_size= knobs). Cases: the form used with the keyboard alone
// submits the two Debian test photos, progress moves, the landmark pictures and at least one
// texture preview appear, the viewer fires its load event with the .glb, every download answers
// 200; a running job is canceled from the page; a non-image file and a photo without a face
// each show their sentence; the history lists, opens and deletes jobs; no console error, no
// request leaves the origin, and axe-core finds no serious or critical violation. With the
// research data (../shared/data/videos), a job with a shared talking-head clip as its
// driving video: the clip plays, the viewer plays the "reenactment" animation and an
// expression slider seeks its animation; "Animate with another video" opens an animation job.
// Screenshots of each step go to SCREENSHOT_DIR (printed).
//
// Usage: node web_app_test.mjs PORTRAIT3D_EXE PHOTOS_DIR SCREENSHOT_DIR

import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { existsSync, mkdirSync, mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import { join } from 'node:path';


const [exe, photos, shots] = process.argv.slice(2);
if (!exe || !photos || !shots) {
  console.error('usage: node web_app_test.mjs PORTRAIT3D_EXE PHOTOS_DIR SCREENSHOT_DIR');
  process.exit(2);
}
const CHROMIUM = '/usr/bin/chromium';
if (!existsSync(join(photos, 'grace_hopper.jpg')) || !existsSync(CHROMIUM)) {
  console.log('skipped: run deploy/install_test_data.sh and install chromium (deploy/test-packages.txt)');
  process.exit(77);
}
const require = createRequire(import.meta.url);
const axeSource = readFileSync(require.resolve('axe-core/axe.min.js'), 'utf8');
const CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic',
  '--no-first-run', '--disable-background-networking', '--disable-component-update',
  '--disable-sync',
  // --disable-gpu leaves WebGL to SwiftShader, which Chromium now runs only when asked to.
  '--enable-unsafe-swiftshader'];
// Small real jobs: the whole pipeline, a few seconds each on 2 cores.
const SMALL = '?iterations=12&view_size=96&texture_size=256';
const started = Date.now();
const elapsed = () => `${((Date.now() - started) / 1000).toFixed(1)} s`;

// `portrait3d serve` on a free port with a fresh data folder; resolves once it listens.
function serve(dataDir) {
  return new Promise((resolve, reject) => {
    const child = spawn(exe, ['--threads', '2', 'serve', '--port', '0', '--data-dir', dataDir,
      '--workers', '1'], { stdio: ['ignore', 'pipe', 'pipe'] });
    let log = '';
    const onData = (chunk) => {
      log += chunk;
      const m = /listening on http:\/\/127\.0\.0\.1:([0-9]+)/.exec(log);
      if (m) resolve({ child, origin: `http://127.0.0.1:${m[1]}`, log: () => log });
    };
    child.stdout.on('data', onData);
    child.stderr.on('data', onData);
    child.on('exit', (code) => reject(new Error(`portrait3d serve exited ${code}:\n${log}`)));
  });
}

const shotPaths = [];
const consoleLog = [];
async function shot(page, name) {
  const path = join(shots, `${String(shotPaths.length + 1).padStart(2, '0')}-${name}.png`);
  await page.screenshot({ path, fullPage: true });
  shotPaths.push(path);
  console.log(`[${elapsed()}] screenshot ${path}`);
}

async function axeCheck(page, label) {
  await page.evaluate(`${axeSource}\n;0`);  // evaluated by the debugger, so the page's CSP allows it
  const result = await page.evaluate(() => window.axe.run(document, { resultTypes: ['violations'] }));
  const bad = result.violations.filter((v) => v.impact === 'serious' || v.impact === 'critical');
  assert.deepEqual(bad.map((v) => `${v.id} (${v.impact}): ${v.nodes.map((n) => n.target).join(', ')}`), [],
    `axe-core on ${label}`);
  console.log(`[${elapsed()}] axe-core on ${label}: ${result.violations.length} minor or moderate, 0 serious or critical`);
}

// Tabs until the element with `id` has focus (at most 40 presses).
async function tabTo(page, id) {
  for (let i = 0; i < 40; ++i) {
    if (await page.evaluate(() => document.activeElement?.id) === id) return;
    await page.keyboard.press('Tab');
  }
  assert.fail(`Tab never reached #${id}`);
}

// Picks a file for a focused file input with the keyboard: Space opens the chooser. Chromium
// now and then drops a press that follows the previous chooser closely (seen on a busy machine:
// no filechooser event at all), so a press that opened nothing is repeated.
async function chooseWithKeyboard(page, id, file) {
  await tabTo(page, id);
  for (let attempt = 1; ; ++attempt) {
    try {
      const [chooser] = await Promise.all([
        page.waitForEvent('filechooser', { timeout: 5000 }),
        page.keyboard.press('Space'),
      ]);
      await chooser.setFiles(file);
      return;
    } catch (error) {
      if (attempt >= 4 || error.name !== 'TimeoutError') throw error;
      await tabTo(page, id);
    }
  }
}

const statusText = (page) => page.locator('#job-status').textContent();

async function main() {
  mkdirSync(shots, { recursive: true });
  const dataDir = mkdtempSync(join(tmpdir(), 'p3d-browser-'));
  const server = await serve(dataDir);
  console.log(`[${elapsed()}] server at ${server.origin}`);
  const { chromium } = await import('playwright-core');
  const browser = await chromium.launch({ executablePath: CHROMIUM, args: CHROMIUM_ARGS });
  try {
    const context = await browser.newContext({ viewport: { width: 1200, height: 900 }, acceptDownloads: true });
    const page = await context.newPage();
    const consoleErrors = [];
    const foreign = [];
    page.on('console', (m) => {
      consoleLog.push(`${m.type()}: ${m.text()}`);
      if (m.type() === 'error') consoleErrors.push(m.text());
    });
    page.on('pageerror', (e) => consoleErrors.push(String(e)));
    page.on('request', (r) => {
      const url = r.url();
      if (!url.startsWith(server.origin) && !url.startsWith('blob:') && !url.startsWith('data:')) foreign.push(url);
    });

    try {
      await cases(page, server, consoleErrors, foreign);
    } catch (e) {
      await shot(page, 'failure').catch(() => {});
      throw e;
    }
  } finally {
    await browser.close();
    server.child.kill('SIGTERM');
    await new Promise((resolve) => server.child.once('exit', resolve));
    rmSync(dataDir, { recursive: true, force: true });
  }
  console.log(`screenshots (${shotPaths.length}):\n${shotPaths.join('\n')}`);
  console.log(`passed in ${elapsed()}`);
}

async function cases(page, server, consoleErrors, foreign) {
    // --- the form, with the keyboard alone ---
    await page.goto(`${server.origin}/${SMALL}`);
    await page.waitForSelector('body[data-ready="true"]');
    assert.equal(await page.locator('#preset option').count(), 3);
    assert.equal(await page.inputValue('#geometry_scale'), '1');
    await axeCheck(page, 'the empty form');
    await page.locator('body').focus();
    await chooseWithKeyboard(page, 'content-file', join(photos, 'grace_hopper.jpg'));
    await chooseWithKeyboard(page, 'style-file', join(photos, 'astronaut.png'));
    await page.waitForSelector('#content-thumb:not([hidden])');
    await page.waitForSelector('#style-thumb:not([hidden])');
    await tabTo(page, 'preset');
    await page.keyboard.press('Home');  // "fast", the first choice
    assert.equal(await page.inputValue('#preset'), 'fast');
    await tabTo(page, 'geometry_scale');
    await page.keyboard.press('ArrowRight');
    assert.equal(await page.inputValue('#geometry_scale'), '1.05');
    await page.keyboard.press('ArrowLeft');
    await tabTo(page, 'seed');
    await page.keyboard.type('7');
    await shot(page, 'form-filled');
    await tabTo(page, 'submit-button');
    const glbLoaded = page.evaluate(() => new Promise((resolve) => {
      document.getElementById('viewer').addEventListener('load', (e) => resolve(e.target.src), { once: true });
    }));
    await page.keyboard.press('Enter');

    // --- watching: progress moves, pictures appear ---
    await page.waitForFunction(() => /^#\/jobs\/[0-9a-f]{32}$/.test(location.hash));
    const jobId = (await page.evaluate(() => location.hash)).slice(7);
    const progressSeen = new Set();
    const poll = setInterval(async () => {
      try { progressSeen.add(Number(await page.locator('#job-progress').getAttribute('value'))); } catch { /* page closing */ }
    }, 100);
    await page.waitForSelector('#live-content[src^="blob:"]', { timeout: 60000 });
    await page.waitForSelector('#live-style[src^="blob:"]');
    await shot(page, 'landmarks');
    await page.waitForSelector('#live-preview[src^="blob:"]:not([hidden])', { timeout: 60000 });
    console.log(`[${elapsed()}] preview shown: ${await page.locator('#live-preview-caption').textContent()}`);
    await shot(page, 'preview');
    const status = await statusText(page);
    assert.match(status, /State: (running|succeeded)/);

    // --- the result ---
    const glbSrc = await Promise.race([glbLoaded,
      new Promise((_, reject) => setTimeout(() => reject(new Error('the viewer never fired load')), 90000))]);
    clearInterval(poll);
    assert.match(glbSrc, /^blob:/);
    const moved = [...progressSeen].filter((p) => p > 0 && p < 1);
    assert.ok(moved.length >= 2, `progress moved through ${JSON.stringify([...progressSeen])}`);
    console.log(`[${elapsed()}] viewer loaded model.glb; progress values seen: ${moved.length} between 0 and 1`);
    assert.match(await statusText(page), /State: succeeded/);
    await page.waitForSelector('#views img[src^="blob:"]');
    assert.match(await page.locator('#scores').textContent(), /Likeness to the person in the photo: [0-9.]+/);
    // The whole picture (on by default) beside the face model, with its style score.
    assert.ok(await page.isChecked('#portrait'), 'the whole picture is asked for by default');
    await page.waitForSelector('#portrait-image[src^="blob:"]');
    assert.match(await page.locator('#portrait-caption').textContent(), /style distance [0-9.]+, the photo's [0-9.]+/);
    // model-viewer keeps src as a property (no attribute), so the bust is waited for by it.
    await page.waitForFunction(() => document.getElementById('bust-viewer').src?.startsWith('blob:'));
    assert.ok(await page.isVisible('#bust-viewer'), 'the bust viewer is shown');
    await page.locator('#viewer').scrollIntoViewIfNeeded();
    await page.waitForTimeout(500);  // the viewer's first frames
    await shot(page, 'result');
    await page.click('#reset-view');
    const hrefs = await page.locator('#downloads a').evaluateAll((links) => links.map((a) => a.href));
    for (const name of ['model.glb', 'result.json', 'views.png', 'portrait.png', 'portrait.glb', 'preview.png', 'landmarks_content.png']) {
      assert.ok(hrefs.some((h) => h.endsWith(`/artifacts/${name}`)), `a download of ${name}`);
    }
    for (const href of hrefs) {
      const res = await page.request.get(href);
      assert.equal(res.status(), 200, href);
    }
    const [download] = await Promise.all([page.waitForEvent('download'),
      page.locator('#downloads a', { hasText: 'model.glb' }).click()]);
    assert.equal(download.suggestedFilename(), 'model.glb');
    console.log(`[${elapsed()}] ${hrefs.length} downloads answered 200`);
    await axeCheck(page, 'the result');

    // --- a file that is not an image: refused before upload ---
    await page.setInputFiles('#content-file', { name: 'notes.jpg', mimeType: 'image/jpeg', buffer: Buffer.from('just some text, not a picture') });
    await page.waitForFunction(() => document.getElementById('content-error').textContent.length > 0);
    assert.match(await page.locator('#content-error').textContent(), /“notes\.jpg” is not a JPEG, PNG or WebP picture/);
    await page.locator('#content-error').scrollIntoViewIfNeeded();
    await shot(page, 'not-an-image');

    // --- a photo without a face: the job fails with its sentence ---
    const noFace = await page.locator('header').screenshot();  // a picture of words, no face
    await page.setInputFiles('#content-file', { name: 'no-face.png', mimeType: 'image/png', buffer: noFace });
    await page.waitForSelector('#content-thumb:not([hidden])');
    await page.click('#submit-button');
    await page.waitForFunction((id) => location.hash.length === 39 && !location.hash.endsWith(id), jobId);
    await page.waitForFunction(() => /no face/.test(document.getElementById('job-error').textContent), null, { timeout: 60000 });
    assert.match(await page.locator('#job-error').textContent(), /The content photo shows no face the service could find\. Choose an image/);
    await shot(page, 'no-face');

    // --- cancel a running job from the page ---
    await page.goto(`${server.origin}/?iterations=2000&view_size=96&texture_size=256`);
    await page.waitForSelector('body[data-ready="true"]');
    await page.setInputFiles('#content-file', join(photos, 'grace_hopper.jpg'));
    await page.setInputFiles('#style-file', join(photos, 'astronaut.png'));
    await page.waitForSelector('#style-thumb:not([hidden])');
    await page.selectOption('#preset', 'fast');
    await page.click('#submit-button');
    await page.waitForFunction(() => /stage: texture/.test(document.getElementById('job-status').textContent), null, { timeout: 60000 });
    await shot(page, 'running-before-cancel');
    await page.click('#cancel-button');
    await page.waitForFunction(() => /State: canceled/.test(document.getElementById('job-status').textContent), null, { timeout: 30000 });
    assert.match(await page.locator('#job-error').textContent(), /canceled/);
    await shot(page, 'canceled');

    // --- history: three jobs, open one, delete one ---
    await page.click('#history-refresh');
    await page.waitForFunction(() => document.querySelectorAll('#history-table tbody tr[data-id]').length === 3);
    const states = await page.locator('#history-table tbody tr td:nth-child(3)').allTextContents();
    assert.deepEqual(states, ['canceled', 'failed: no face', 'succeeded']);
    await page.waitForSelector(`#history-table tr[data-id="${jobId}"] img[src^="blob:"]`);
    await page.locator('#history').scrollIntoViewIfNeeded();
    await shot(page, 'history');
    await page.locator(`#history-table tr[data-id="${jobId}"] a`).click();
    await page.waitForFunction(() => /State: succeeded/.test(document.getElementById('job-status').textContent));
    await page.locator('#history-table tbody tr').first().getByRole('button', { name: /^Delete/ }).click();
    await page.waitForFunction(() => document.querySelectorAll('#history-table tbody tr[data-id]').length === 2);
    await axeCheck(page, 'the history');

    await reenactmentCase(page, server);

    assert.deepEqual(consoleErrors, [], 'console errors');
    assert.deepEqual(foreign, [], 'requests that left the origin');
    console.log(`[${elapsed()}] no console errors, no request left ${server.origin}`);
}

// A shared talking-head clip (169 frames; the man opens his mouth wide, so the result has a
// named expression to set).
const SHARED_VIDEO = join(import.meta.dirname ?? '.', '../../../shared/data/videos/talking_man_tpsmm.mp4');
function shortClip() {
  return existsSync(SHARED_VIDEO) ? SHARED_VIDEO : null;
}

async function reenactmentCase(page, server) {
  const clip = shortClip();
  if (!clip) {
    console.log(`[${elapsed()}] reenactment case skipped: no ${SHARED_VIDEO}`);
    return;
  }
  await page.goto(`${server.origin}/${SMALL}`);
  await page.waitForSelector('body[data-ready="true"]');
  await page.setInputFiles('#content-file', join(photos, 'grace_hopper.jpg'));
  await page.setInputFiles('#style-file', join(photos, 'astronaut.png'));
  await page.setInputFiles('#driving-file', clip);
  await page.waitForSelector('#style-thumb:not([hidden])');
  await page.selectOption('#preset', 'fast');
  await page.click('#submit-button');
  await page.waitForSelector('#reenactment-video[src^="blob:"]', { timeout: 120000 });
  // The clip plays in Chromium.
  const played = await page.evaluate(async () => {
    const video = document.getElementById('reenactment-video');
    await video.play();
    await new Promise((resolve) => setTimeout(resolve, 300));
    return { time: video.currentTime, width: video.videoWidth, error: video.error?.code ?? null };
  });
  assert.equal(played.error, null);
  assert.ok(played.width > 0 && played.time > 0, `the clip played: ${JSON.stringify(played)}`);
  // The animated model: its animations are listed and the motion plays.
  await page.waitForFunction(() => document.getElementById('viewer').availableAnimations?.includes('reenactment'), null, { timeout: 30000 });
  await page.click('#play-motion');
  await page.waitForFunction(() => {
    const viewer = document.getElementById('viewer');
    return viewer.animationName === 'reenactment' && !viewer.paused && viewer.currentTime > 0;
  }, null, { timeout: 10000 });
  assert.equal(await page.getAttribute('#play-motion', 'aria-pressed'), 'true');
  await shot(page, 'reenactment-playing');
  // An expression slider: its animation, paused at the slider's value.
  const slider = page.locator('#expressions input[type="range"]').first();
  const name = await slider.getAttribute('data-expression');
  await slider.fill('0.5');
  // The page seeks once the viewer has switched animations.
  await page.waitForFunction(() => document.getElementById('viewer').currentTime === 0.5, null, { timeout: 10000 })
    .catch(() => {});
  const seeked = await page.evaluate(() => {
    const viewer = document.getElementById('viewer');
    return { name: viewer.animationName, paused: viewer.paused, time: viewer.currentTime };
  });
  assert.deepEqual(seeked, { name: `expression:${name}`, paused: true, time: 0.5 });
  await shot(page, 'expression');
  await axeCheck(page, 'the animated result');
  // Animate with another video: a new job of kind animation, opened by the page.
  const parentHash = await page.evaluate(() => location.hash);
  await page.setInputFiles('#animate-file', clip);
  await page.click('#animate-button');
  await page.waitForFunction((hash) => location.hash.length === 39 && location.hash !== hash, parentHash);
  await page.waitForFunction(() => /animation of/.test(document.getElementById('job-title').textContent));
  await page.waitForSelector('#reenactment-video[src^="blob:"]', { timeout: 60000 });
  console.log(`[${elapsed()}] reenactment: the clip and the motion played, an animation job finished`);
}

main().catch((e) => {
  console.error(e);
  console.log(`console of the page:\n${consoleLog.join('\n')}`);
  console.log(`screenshots so far:\n${shotPaths.join('\n')}`);
  process.exit(1);
});
