// The page: a submission form built from GET /v1/limits, a job watched through its events with
// live pictures, the result in a 3D viewer, and the key's recent jobs.

import {
  ApiError, TERMINAL, animateJob, blobUrl, deleteJob, fetchJson, followEvents, getJob, getLimits, listJobs,
  setApiKey, submitJob,
} from './api.js';
import { PART_NAMES, describeProblem, formatBytes, formatMegapixels, formatSeconds } from './messages.js';

const $ = (id) => document.getElementById(id);
const PARTS = ['content', 'style'];
const STAGES = {
  tracking: 'following the face through the driving video', geometry: 'finding the faces and shaping the mesh',
  texture: 'painting the texture', export: 'writing the model and views',
};

let limits = null;
const picked = { content: null, style: null, driving: null };  // {file, box} per image; {file}
let current = null;  // {id, abort, urls: Map name -> blob URL, samples}

function problemText(error) {
  return error instanceof ApiError ? describeProblem(error.problem, limits)
    : `Something went wrong in the page (${error.message}). Reload it and try again.`;
}

// --- the form ------------------------------------------------------------------------------

function setUpControl(name, spec, step) {
  const input = $(name);
  input.min = spec.minimum;
  input.max = spec.maximum;
  input.step = step;
  input.value = spec.default;
  const output = $(`${name}-value`);
  const show = () => { output.textContent = Number(input.value).toFixed(2); };
  input.addEventListener('input', show);
  show();
}

function buildForm() {
  const p = limits.params;
  const preset = $('preset');
  for (const choice of p.preset.choices) {
    preset.add(new Option(choice, choice, false, choice === p.preset.default));
  }
  setUpControl('geometry_scale', p.geometry_scale, 0.05);
  setUpControl('style_weight', p.style_weight, 0.1);
  setUpControl('content_weight', p.content_weight, 0.1);
  setUpControl('likeness_floor', p.likeness_floor, 0.05);
  $('seed').min = p.seed.minimum;
  $('seed').value = p.seed.default;
  $('portrait').checked = p.portrait.default;
  const u = limits.upload;
  $('limits-help').textContent = `JPEG, PNG or WebP, up to ${formatBytes(u.max_bytes)} and ` +
    `${formatMegapixels(u.max_pixels)}, at least ${u.min_side} pixels a side.`;
  const v = limits.video;
  $('driving-help').textContent += ` MP4, MOV or WebM, up to ${formatBytes(v.max_bytes)}, ` +
    `${formatSeconds(v.max_seconds)} and ${v.max_frames} frames.`;
  if (limits.api_key_required) {
    $('key-row').hidden = false;
    $('api-key').value = sessionStorage.getItem('p3d-key') || '';
    setApiKey($('api-key').value);
    $('api-key').addEventListener('change', () => {
      sessionStorage.setItem('p3d-key', $('api-key').value);
      setApiKey($('api-key').value);
      refreshHistory();
    });
  }
}

// The type from the first bytes, as the server sniffs it (never the file name or its claim).
async function sniffType(file) {
  const b = new Uint8Array(await file.slice(0, 12).arrayBuffer());
  const ascii = (from, to) => String.fromCharCode(...b.slice(from, to));
  if (b[0] === 0xff && b[1] === 0xd8 && b[2] === 0xff) return 'image/jpeg';
  if (b[0] === 0x89 && ascii(1, 4) === 'PNG') return 'image/png';
  if (ascii(0, 4) === 'RIFF' && ascii(8, 12) === 'WEBP') return 'image/webp';
  return '';
}

// The checks the server makes, before anything is uploaded; returns a sentence or ''.
async function checkImage(part, file) {
  const u = limits.upload;
  const name = PART_NAMES[part];
  if (file.size > u.max_bytes) {
    return `The ${name} is ${formatBytes(file.size)}; the limit is ${formatBytes(u.max_bytes)}. ` +
      'Save it smaller (fewer pixels or a JPEG) and choose it again.';
  }
  if (!(await sniffType(file))) {
    return `“${file.name}” is not a JPEG, PNG or WebP picture. Choose a photo or a scan of ` +
      'an artwork in one of those formats.';
  }
  let bitmap;
  try {
    bitmap = await createImageBitmap(file);
  } catch {
    return `“${file.name}” looks like a picture but cannot be read (it may be damaged or cut ` +
      'short). Choose another file.';
  }
  const { width, height } = bitmap;
  bitmap.close();
  if (width * height > u.max_pixels) {
    return `The ${name} has ${formatMegapixels(width * height)}; the limit is ` +
      `${formatMegapixels(u.max_pixels)}. Scale it down and choose it again.`;
  }
  if (Math.min(width, height) < u.min_side) {
    return `The ${name} is ${width} x ${height} pixels; it needs at least ${u.min_side} a side.`;
  }
  return '';
}

// The driving video's checks before upload: type and size from the file, duration and frame
// size from the browser's reading of it. A file the browser cannot play (some MOV codecs) is
// left to the server, which decodes what Chromium may not.
function videoMetadata(file) {
  return new Promise((resolve) => {
    const video = document.createElement('video');
    const url = URL.createObjectURL(file);
    const done = (value) => {
      URL.revokeObjectURL(url);
      resolve(value);
    };
    video.preload = 'metadata';
    video.muted = true;
    video.addEventListener('loadedmetadata', () => done({ seconds: video.duration, width: video.videoWidth, height: video.videoHeight }), { once: true });
    video.addEventListener('error', () => done(null), { once: true });
    video.src = url;
  });
}

async function checkVideo(file) {
  const v = limits.video;
  if (file.size > v.max_bytes) {
    return `The driving video is ${formatBytes(file.size)}; the limit is ${formatBytes(v.max_bytes)}. ` +
      'Cut it shorter or save it at a lower quality, then choose it again.';
  }
  const b = new Uint8Array(await file.slice(0, 12).arrayBuffer());
  const box = String.fromCharCode(...b.slice(4, 8));
  const matroska = b[0] === 0x1a && b[1] === 0x45 && b[2] === 0xdf && b[3] === 0xa3;
  if (!matroska && !['ftyp', 'moov', 'mdat', 'wide', 'free', 'skip'].includes(box)) {
    return `“${file.name}” is not an MP4, MOV or WebM video. Choose a video in one of those formats.`;
  }
  const meta = await videoMetadata(file);
  if (meta && Number.isFinite(meta.seconds) && meta.seconds > v.max_seconds) {
    return `The driving video lasts ${formatSeconds(meta.seconds)}; the limit is ` +
      `${formatSeconds(v.max_seconds)}. Cut it shorter and choose it again.`;
  }
  if (meta && meta.width * meta.height > v.max_pixels) {
    return `The driving video's frames have ${formatMegapixels(meta.width * meta.height)}; the limit ` +
      `is ${formatMegapixels(v.max_pixels)}. Scale it down and choose it again.`;
  }
  return '';
}

async function pickVideo(input, errorId) {
  const error = $(errorId);
  error.textContent = '';
  const file = input.files[0];
  if (!file) return null;
  const problem = await checkVideo(file);
  if (problem) {
    error.textContent = problem;
    input.value = '';
    return null;
  }
  return file;
}

async function pick(part, file) {
  const error = $(`${part}-error`);
  const thumb = $(`${part}-thumb`);
  error.textContent = '';
  picked[part] = null;
  clearBox(part);
  if (thumb.src) URL.revokeObjectURL(thumb.src);
  thumb.removeAttribute('src');
  thumb.hidden = true;
  if (!file) return;
  const problem = await checkImage(part, file);
  if (problem) {
    error.textContent = problem;
    $(`${part}-file`).value = '';
    return;
  }
  picked[part] = { file, box: null };
  thumb.src = URL.createObjectURL(file);
  thumb.alt = `Chosen ${PART_NAMES[part]}: ${file.name}`;
  thumb.hidden = false;
}

// Marking the face: a box dragged on a thumbnail becomes content_box / style_box, which
// replaces the face detector's box (for an image where no face is found).
function clearBox(part) {
  $(`${part}-drop`).querySelector('.face-box')?.remove();
}

function setUpBoxDrawing(part) {
  const thumb = $(`${part}-thumb`);
  let start = null;
  const point = (e) => {
    const r = thumb.getBoundingClientRect();
    return { x: Math.min(Math.max(e.clientX - r.left, 0), r.width), y: Math.min(Math.max(e.clientY - r.top, 0), r.height), r };
  };
  thumb.addEventListener('pointerdown', (e) => {
    if (!picked[part]) return;
    e.preventDefault();
    thumb.setPointerCapture(e.pointerId);
    start = point(e);
  });
  thumb.addEventListener('pointermove', (e) => {
    if (!start) return;
    const p = point(e);
    let box = $(`${part}-drop`).querySelector('.face-box');
    if (!box) {
      box = document.createElement('div');
      box.className = 'face-box';
      $(`${part}-drop`).append(box);
    }
    const left = Math.min(start.x, p.x) + thumb.offsetLeft;
    const top = Math.min(start.y, p.y) + thumb.offsetTop;
    box.style.left = `${left}px`;
    box.style.top = `${top}px`;
    box.style.width = `${Math.abs(p.x - start.x)}px`;
    box.style.height = `${Math.abs(p.y - start.y)}px`;
  });
  thumb.addEventListener('pointerup', (e) => {
    if (!start) return;
    const p = point(e);
    const scale = thumb.naturalWidth / p.r.width;
    const w = Math.abs(p.x - start.x) * scale;
    const h = Math.abs(p.y - start.y) * scale;
    if (w >= 8 && h >= 8) {
      picked[part].box = [Math.min(start.x, p.x) * scale, Math.min(start.y, p.y) * scale, w, h].map(Math.round);
      $(`${part}-error`).textContent = `Face marked on the ${PART_NAMES[part]}; it will be used instead of the face detector.`;
    } else {
      picked[part].box = null;
      clearBox(part);
    }
    start = null;
  });
}

function setUpPicker(part) {
  const input = $(`${part}-file`);
  const drop = $(`${part}-drop`);
  input.addEventListener('change', () => pick(part, input.files[0]));
  drop.addEventListener('dragover', (e) => {
    e.preventDefault();
    drop.classList.add('over');
  });
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('drop', (e) => {
    e.preventDefault();
    drop.classList.remove('over');
    const file = e.dataTransfer.files[0];
    if (!file) return;
    const list = new DataTransfer();
    list.items.add(file);
    input.files = list.files;
    pick(part, file);
  });
  setUpBoxDrawing(part);
}

function formParams() {
  const params = {
    preset: $('preset').value,
    seed: Math.max(0, Math.floor(Number($('seed').value) || 0)),
    geometry_scale: Number($('geometry_scale').value),
    style_weight: Number($('style_weight').value),
    content_weight: Number($('content_weight').value),
    likeness_floor: Number($('likeness_floor').value),
    portrait: $('portrait').checked,
  };
  // Developer knobs of the API, kept out of the form: ?iterations=8&view_size=96 in the URL.
  const query = new URLSearchParams(location.search);
  for (const name of ['iterations', 'view_size', 'texture_size']) {
    if (query.has(name)) params[name] = Number(query.get(name));
  }
  for (const part of PARTS) {
    if (picked[part]?.box) params[`${part}_box`] = picked[part].box;
  }
  return params;
}

async function onSubmit(event) {
  event.preventDefault();
  const formError = $('form-error');
  formError.textContent = '';
  const missing = PARTS.filter((part) => !picked[part]);
  if (missing.length) {
    formError.textContent = `Choose a ${missing.map((p) => PART_NAMES[p]).join(' and a ')} first.`;
    $(`${missing[0]}-file`).focus();
    return;
  }
  const button = $('submit-button');
  button.disabled = true;
  try {
    const job = await submitJob(picked.content.file, picked.style.file, formParams(), picked.driving);
    location.hash = `#/jobs/${job.id}`;  // opens it (onHashChange)
    refreshHistory();
  } catch (e) {
    formError.textContent = problemText(e);
  } finally {
    button.disabled = false;
  }
}

// --- watching a job --------------------------------------------------------------------------

function closeCurrent() {
  if (!current) return;
  current.abort.abort();
  for (const url of current.urls.values()) URL.revokeObjectURL(url);
  current = null;
}

// Time left from how fast progress moved over the last half minute of this page's samples.
function estimateLeft(job) {
  const now = performance.now() / 1000;
  const samples = current.samples;
  samples.push({ t: now, p: job.progress });
  while (samples.length > 2 && now - samples[0].t > 30) samples.shift();
  const first = samples[0];
  const rate = (job.progress - first.p) / (now - first.t);
  if (!(rate > 0) || now - first.t < 2) return '';
  return `about ${formatSeconds((1 - job.progress) / rate)} left`;
}

function statusLine(job) {
  const parts = [`State: ${job.state}`];
  if (job.state === 'queued') {
    parts.push(job.queue_position === 0 ? 'next to run'
      : `${job.queue_position} job${job.queue_position === 1 ? '' : 's'} ahead`);
  }
  if (job.state === 'running') {
    if (job.stage) parts.push(`stage: ${job.stage} (${STAGES[job.stage] || job.stage})`);
    if (job.live?.steps) parts.push(`step ${job.live.step} of ${job.live.steps}`);
    parts.push(`${Math.round(job.progress * 100)} %`);
    const left = estimateLeft(job);
    if (left) parts.push(left);
    if (job.cancel_requested) parts.push('canceling…');
  }
  return parts.join(' · ');
}

async function showPicture(img, href) {
  const url = await blobUrl(href);
  if (!current) {
    URL.revokeObjectURL(url);
    return;
  }
  const old = current.urls.get(img.id);
  current.urls.set(img.id, url);
  img.src = url;
  img.hidden = false;
  if (old) URL.revokeObjectURL(old);
}

const LIVE_IMAGES = { 'landmarks_content.png': 'live-content', 'landmarks_style.png': 'live-style', 'preview.png': 'live-preview' };

function showLive(job) {
  if (!job.live) return;
  // A picture's href changes exactly when the job rewrites it.
  $('live').hidden = job.live.pictures.length === 0;
  for (const picture of job.live.pictures) {
    const img = $(LIVE_IMAGES[picture.name]);
    if (!img || img.dataset.href === picture.href) continue;
    img.dataset.href = picture.href;
    showPicture(img, picture.href).catch(() => {});  // the next event brings a newer one
    if (picture.name === 'preview.png') {
      $('live-preview-caption').textContent = job.stage === 'texture'
        ? `Texture preview at painting step ${job.live.step} of ${job.live.steps}`
        : 'The painted texture';
    }
  }
}

function showJob(job) {
  if (!current || job.id !== current.id) return;
  $('job-title').textContent = job.kind === 'animation'
    ? `Job ${job.id.slice(0, 8)}: animation of ${job.parent.slice(0, 8)}` : `Job ${job.id.slice(0, 8)}`;
  $('job-status').textContent = statusLine(job);
  $('job-progress').value = job.progress;
  $('cancel-button').hidden = TERMINAL.has(job.state) || job.cancel_requested;
  showLive(job);
  if (job.state === 'failed') {
    $('job-error').textContent = describeProblem(job.error || { code: 'internal' }, limits);
  } else if (job.state === 'canceled') {
    $('job-error').textContent = 'The job was canceled.';
  }
  if (job.state === 'succeeded') showResult(job);
}

async function openJob(id) {
  closeCurrent();
  current = { id, abort: new AbortController(), urls: new Map(), samples: [] };
  const watching = current;
  $('job').hidden = false;
  $('result').hidden = true;
  $('live').hidden = true;
  $('job-error').textContent = '';
  $('job-status').textContent = 'Loading…';
  for (const img of document.querySelectorAll('#live img')) {
    img.removeAttribute('src');
    delete img.dataset.href;
  }
  $('live-preview').hidden = true;
  $('live-preview-caption').textContent = 'Texture preview appears once painting starts';
  try {
    const job = await getJob(id);
    showJob(job);
    if (TERMINAL.has(job.state)) return;
    const final = await followEvents(id, showJob, {
      signal: watching.abort.signal,
      onReconnect: () => { if (current === watching) $('job-status').textContent += ' · reconnecting…'; },
    });
    if (final) refreshHistory();
  } catch (e) {
    if (current === watching) $('job-error').textContent = problemText(e);
  }
}

async function cancelCurrent() {
  if (!current) return;
  try {
    const job = await deleteJob(current.id);
    if (job) showJob(job);
    refreshHistory();
  } catch (e) {
    $('job-error').textContent = problemText(e);
  }
}

// --- the result ------------------------------------------------------------------------------

function artifactHref(job, name) {
  return job.artifacts.find((a) => a.name === name)?.href;
}

function describeScores(scores) {
  if (!scores?.result) return ['No scores were recorded for this result.'];
  const r = scores.result;
  const photo = scores.photo_texture;
  const lines = [];
  const likeness = r.identity_cosine;
  lines.push(`Likeness to the person in the photo: ${likeness.toFixed(2)} on a scale where 1 is ` +
    'the same face' + (photo ? ` (the photo's own texture on this shape scores ${photo.identity_cosine.toFixed(2)}, ` +
    `so the result keeps ${Math.round(100 * likeness / photo.identity_cosine)} % of it).` : '.'));
  if (photo) {
    const closer = 1 - r.style_distance / photo.style_distance;
    lines.push(`Distance from the artwork's style: ${r.style_distance.toFixed(2)} against ` +
      `${photo.style_distance.toFixed(2)} for the unstyled photo (0 would be the artwork itself): ` +
      (closer > 0 ? `${Math.round(100 * closer)} % closer to the artwork's colours and strokes.`
        : 'no closer to the artwork than the photo; try a higher style strength.'));
  } else {
    lines.push(`Distance from the artwork's style: ${r.style_distance.toFixed(2)} (0 would be the artwork itself).`);
  }
  return lines;
}

// The morph targets a viewer can set one at a time: every name after the motion's basis
// (result.json or, for an animation job, animation.json: reenactment).
function namedExpressions(reenactment) {
  if (!reenactment?.morph_targets) return [];
  return reenactment.morph_targets.slice(reenactment.basis_size || 0);
}

function showMotion(reenactment) {
  const viewer = $('viewer');
  const play = $('play-motion');
  const box = $('expressions');
  $('motion').hidden = !reenactment;
  box.replaceChildren(box.querySelector('legend'));
  viewer.pause();
  viewer.removeAttribute('animation-name');
  play.textContent = 'Play the motion';
  play.setAttribute('aria-pressed', 'false');
  if (!reenactment) return;
  const names = namedExpressions(reenactment);
  box.hidden = names.length === 0;
  for (const name of names) {
    const row = document.createElement('div');
    row.className = 'row';
    const id = `expression-${name}`;
    const label = document.createElement('label');
    label.htmlFor = id;
    label.textContent = name.replace(/_/g, ' ');
    const slider = document.createElement('input');
    Object.assign(slider, { id, type: 'range', min: '0', max: '1', step: '0.05', value: '0' });
    slider.dataset.expression = name;
    const output = document.createElement('output');
    output.htmlFor = id;
    output.textContent = '0.00';
    // An expression's animation runs its weight from 0 to 1 over 1 s: seeking sets it.
    slider.addEventListener('input', async () => {
      for (const other of box.querySelectorAll('input[type="range"]')) {
        if (other !== slider) other.value = '0';
      }
      for (const out of box.querySelectorAll('output')) out.textContent = Number(out.previousSibling.value).toFixed(2);
      // The viewer starts a newly named animation from 0 when it next updates: seek after that.
      const wanted = `expression:${name}`;
      if (viewer.animationName !== wanted) {
        viewer.animationName = wanted;
        await viewer.updateComplete;
      }
      viewer.pause();
      viewer.currentTime = Number(slider.value);
      play.textContent = 'Play the motion';
      play.setAttribute('aria-pressed', 'false');
    });
    row.append(label, slider, output);
    box.append(row);
  }
}

function toggleMotion() {
  const viewer = $('viewer');
  const play = $('play-motion');
  if (viewer.paused || viewer.animationName !== 'reenactment') {
    if (viewer.animationName !== 'reenactment') {
      viewer.animationName = 'reenactment';
      viewer.currentTime = 0;
      for (const slider of $('expressions').querySelectorAll('input[type="range"]')) slider.value = '0';
    }
    viewer.play({ repetitions: Infinity });
    play.textContent = 'Pause the motion';
    play.setAttribute('aria-pressed', 'true');
  } else {
    viewer.pause();
    play.textContent = 'Play the motion';
    play.setAttribute('aria-pressed', 'false');
  }
}

async function showClip(job) {
  const video = $('reenactment-video');
  const href = artifactHref(job, 'reenactment.webm');
  $('reenactment').hidden = !href;
  if (!href) {
    video.removeAttribute('src');
    return;
  }
  const url = await blobUrl(href);
  if (!current || current.id !== job.id) {
    URL.revokeObjectURL(url);
    return;
  }
  current.urls.set('clip', url);
  video.src = url;
}

async function onAnimate() {
  const error = $('animate-error');
  const file = await pickVideo($('animate-file'), 'animate-error');
  if (!file) {
    if (!error.textContent) error.textContent = 'Choose a driving video first.';
    return;
  }
  const button = $('animate-button');
  button.disabled = true;
  try {
    const job = await animateJob(current.id, file);
    $('animate-file').value = '';
    location.hash = `#/jobs/${job.id}`;  // opens the new job (onHashChange)
    refreshHistory();
  } catch (e) {
    error.textContent = problemText(e);
  } finally {
    button.disabled = false;
  }
}

// The whole picture, or why it was not made (a job delivers its face result either way).
function showPortrait(job, record) {
  const figure = $('portrait-figure');
  const href = artifactHref(job, 'portrait.png');
  figure.hidden = !record;
  if (!record) return;
  const img = $('portrait-image');
  img.hidden = !href;
  if (href) {
    const s = record.scores;
    $('portrait-caption').textContent = 'The whole picture' + (s && 'style_distance' in s
      ? ` (style distance ${s.style_distance.toFixed(2)}, the photo's ${s.photo_style_distance.toFixed(2)})`
      : '');
    showPicture(img, href).catch(() => {});
  } else {
    $('portrait-caption').textContent =
      `The whole picture was not made: ${record.skipped?.message || 'no picture'}`;
  }
}

// The bust in its own viewer, or why it was not made.
async function showBust(job, record, watching) {
  const figure = $('bust-figure');
  const href = artifactHref(job, 'portrait.glb');
  figure.hidden = !record;
  const viewer = $('bust-viewer');
  viewer.hidden = !href;
  if (!record) return;
  if (!href) {
    $('bust-caption').textContent = `The bust was not made: ${record.skipped?.message || 'no model'}`;
    return;
  }
  $('bust-caption').textContent = 'The bust: the whole person in 3D, in the same pose as the face';
  const url = await blobUrl(href);
  if (current !== watching) {
    URL.revokeObjectURL(url);
    return;
  }
  current.urls.set('bust', url);
  viewer.src = url;
}

async function showResult(job) {
  const watching = current;
  $('result').hidden = false;
  const viewer = $('viewer');
  const glb = artifactHref(job, 'model.glb');
  const record = artifactHref(job, 'result.json') || artifactHref(job, 'animation.json');
  const [modelUrl, resultJson] = await Promise.all([
    glb ? blobUrl(glb) : null,
    record ? fetchJson(record).catch(() => null) : null,
  ]);
  if (current !== watching) {
    if (modelUrl) URL.revokeObjectURL(modelUrl);
    return;
  }
  if (modelUrl) {
    current.urls.set('model', modelUrl);
    viewer.src = modelUrl;
  }
  showMotion(resultJson?.reenactment);
  showClip(job).catch((e) => { $('job-error').textContent = problemText(e); });
  // A stylization can be animated again; an animation is animated through its parent.
  $('animate').hidden = job.kind === 'animation' || !artifactHref(job, 'rig.json');
  $('animate-error').textContent = '';
  const scores = $('scores');
  scores.replaceChildren(...describeScores(resultJson?.scores).map((text) => {
    const p = document.createElement('p');
    p.textContent = text;
    return p;
  }));
  showPortrait(job, resultJson?.portrait);
  showBust(job, resultJson?.bust, watching).catch((e) => { $('job-error').textContent = problemText(e); });
  const views = $('views');
  views.replaceChildren();
  for (const view of resultJson?.views || []) {
    const href = artifactHref(job, view.file);
    if (!href) continue;
    const figure = document.createElement('figure');
    const img = document.createElement('img');
    img.id = `view-${view.name}`;
    img.alt = `Rendered view ${view.name} (yaw ${view.yaw_deg}°, pitch ${view.pitch_deg}°)`;
    const caption = document.createElement('figcaption');
    caption.textContent = view.name;
    figure.append(img, caption);
    views.append(figure);
    showPicture(img, href).catch(() => {});
  }
  const list = $('downloads');
  list.replaceChildren(...job.artifacts.map((a) => {
    const li = document.createElement('li');
    const link = document.createElement('a');
    link.href = a.href;
    link.download = a.name.replace('/', '-');
    link.textContent = a.name;
    link.addEventListener('click', (e) => downloadWithKey(e, a));
    li.append(link, ` (${formatBytes(a.size)}, ${a.media_type})`);
    return li;
  }));
}

// Without a key a plain link downloads; with one, the file is fetched with it first.
async function downloadWithKey(event, artifact) {
  if (!limits?.api_key_required) return;
  event.preventDefault();
  try {
    const url = await blobUrl(artifact.href);
    const a = document.createElement('a');
    a.href = url;
    a.download = artifact.name.replace('/', '-');
    a.click();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  } catch (e) {
    $('job-error').textContent = problemText(e);
  }
}

function resetView() {
  const viewer = $('viewer');
  viewer.cameraOrbit = 'auto auto auto';
  viewer.cameraTarget = 'auto auto auto';
  viewer.fieldOfView = 'auto';
  viewer.jumpCameraToGoal();
}

// --- history ---------------------------------------------------------------------------------

const historyUrls = [];

function historyRow(job) {
  const tr = document.createElement('tr');
  tr.dataset.id = job.id;
  const pictureCell = document.createElement('td');
  const preview = artifactHref(job, 'preview.png');
  if (preview) {
    const img = document.createElement('img');
    img.className = 'history-thumb';
    img.alt = `Preview of job ${job.id.slice(0, 8)}`;
    blobUrl(preview).then((url) => { historyUrls.push(url); img.src = url; }).catch(() => {});
    pictureCell.append(img);
  }
  const when = document.createElement('td');
  const link = document.createElement('a');
  link.href = `#/jobs/${job.id}`;
  link.textContent = new Date(job.created_at).toLocaleString();
  link.setAttribute('aria-label', `Open job ${job.id.slice(0, 8)} of ${link.textContent}`);
  when.append(link);
  const state = document.createElement('td');
  state.textContent = (job.kind === 'animation' ? 'animation ' : '') + job.state +
    (job.error ? `: ${job.error.code.replace(/_/g, ' ')}` : '');
  const actions = document.createElement('td');
  const button = document.createElement('button');
  button.type = 'button';
  const finished = TERMINAL.has(job.state);
  button.textContent = finished ? 'Delete' : 'Cancel';
  button.setAttribute('aria-label', `${button.textContent} job ${job.id.slice(0, 8)}`);
  button.addEventListener('click', async () => {
    try {
      await deleteJob(job.id);
      if (current?.id === job.id) {
        if (finished) {
          closeCurrent();
          $('job').hidden = true;
          $('result').hidden = true;
          history.replaceState(null, '', location.pathname + location.search);
        }
      }
      refreshHistory();
    } catch (e) {
      $('history-error').textContent = problemText(e);
    }
  });
  actions.append(button);
  tr.append(pictureCell, when, state, actions);
  return tr;
}

// One refresh at a time; one asked for meanwhile (a delete, a cancel, a new job) runs once more
// after it, so the list never stays as it was before that change.
let historyBusy = null;
let historyAgain = false;
async function refreshHistory() {
  if (historyBusy) {
    historyAgain = true;
    return historyBusy;
  }
  historyBusy = (async () => {
    do {
      historyAgain = false;
      await loadHistory();
    } while (historyAgain);
    historyBusy = null;
  })();
  return historyBusy;
}

async function loadHistory() {
  $('history-error').textContent = '';
  try {
    const { jobs } = await listJobs();
    for (const url of historyUrls.splice(0)) URL.revokeObjectURL(url);
    const body = $('history-table').tBodies[0];
    body.replaceChildren(...jobs.map(historyRow));
    if (!jobs.length) {
      const tr = document.createElement('tr');
      const td = document.createElement('td');
      td.colSpan = 4;
      td.textContent = 'No jobs yet.';
      tr.append(td);
      body.append(tr);
    }
  } catch (e) {
    $('history-error').textContent = problemText(e);
  }
}

// --- start -----------------------------------------------------------------------------------

function onHashChange() {
  const m = /^#\/jobs\/([0-9a-f]{32})$/.exec(location.hash);
  if (m && m[1] !== current?.id) openJob(m[1]);
}

async function main() {
  try {
    limits = await getLimits();
  } catch (e) {
    $('form-error').textContent = problemText(e);
    return;
  }
  buildForm();
  for (const part of PARTS) setUpPicker(part);
  $('driving-file').addEventListener('change', async () => {
    picked.driving = await pickVideo($('driving-file'), 'driving-error');
  });
  $('play-motion').addEventListener('click', toggleMotion);
  $('animate-button').addEventListener('click', onAnimate);
  $('job-form').addEventListener('submit', onSubmit);
  $('cancel-button').addEventListener('click', cancelCurrent);
  $('reset-view').addEventListener('click', resetView);
  $('history-refresh').addEventListener('click', refreshHistory);
  window.addEventListener('hashchange', onHashChange);
  onHashChange();
  refreshHistory();
  document.body.dataset.ready = 'true';
}

main();
