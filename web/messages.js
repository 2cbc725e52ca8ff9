// Problems of the API (problem+json "code", openapi.yaml) and of the page's own checks as
// sentences that say what happened and what to do next.

export function formatBytes(bytes) {
  if (bytes >= 1 << 20) return `${(bytes / (1 << 20)).toFixed(bytes % (1 << 20) ? 1 : 0)} MB`;
  if (bytes >= 1 << 10) return `${Math.round(bytes / (1 << 10))} KB`;
  return `${bytes} bytes`;
}

export function formatMegapixels(pixels) {
  return `${(pixels / 1e6).toFixed(pixels % 1e6 ? 1 : 0)} megapixels`;
}

export const PART_NAMES = { content: 'content photo', style: 'style artwork', driving: 'driving video' };

export function formatSeconds(s) {
  if (s < 60) return `${Math.max(1, Math.round(s))} s`;
  return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
}

// A problem's detail, or a failed job's error message (GET /v1/jobs/{id}: error.message).
function detailOf(problem) {
  return problem.detail || problem.message || '';
}

// Which image a problem is about: its field, or the "content ..." / "style ..." its detail
// starts with (the pipeline's messages name the image).
function partOf(problem) {
  const text = `${problem.field || ''} ${detailOf(problem)}`.toLowerCase();
  if (/^\s*content|content image|content photo/.test(text)) return 'content';
  if (/^\s*style|style image|style artwork/.test(text)) return 'style';
  if (/^\s*driving|video/.test(text)) return 'driving';
  return '';
}

// `problem` is a problem+json body or a failed job's error; `limits` is GET /v1/limits (for the
// numbers a sentence quotes) and may be null.
export function describeProblem(problem, limits) {
  const part = partOf(problem);
  const image = part ? `The ${PART_NAMES[part]}` : 'An image';
  const upload = limits?.upload;
  const video = limits?.video;
  switch (problem.code) {
    case 'invalid_video':
      return 'The driving video is not an MP4, MOV or WebM video the service can read (it may ' +
        'be another kind of file, damaged or cut short). Choose another video.';
    case 'video_too_large':
      return 'The driving video is over the limits' + (video ? ` (${formatBytes(video.max_bytes)}, ` +
        `${formatSeconds(video.max_seconds)}, ${video.max_frames} frames, ` +
        `${formatMegapixels(video.max_pixels)} a frame)` : '') + '. Cut it shorter or scale it ' +
        'down, then choose it again.';
    case 'conflict':
      return 'This job cannot be animated yet: only a job that has succeeded can. Wait until it ' +
        'has finished, or stylize the images again if it failed.';
    case 'no_face':
      if (part === 'driving') {
        return 'No face was found in any frame of the driving video. Choose a clip where one ' +
          'face looks towards the camera.';
      }
      return `${image === 'An image' ? 'One of the images' : image} shows no face the service ` +
        'could find. Choose an image where one face looks towards the camera and is not ' +
        'hidden, or mark the face: drag a box around it on the thumbnail above, then stylize again.';
    case 'face_too_small':
      return `The face in the ${PART_NAMES[part] || 'image'} is too small to work with. Crop ` +
        'the image around the face or choose one where the face fills more of the picture.';
    case 'invalid_image':
      return `${image} is not a JPEG, PNG or WebP picture the service can read (it may be ` +
        'another kind of file, damaged, cut short, or too small). Choose another file.';
    case 'payload_too_large':
      return `${image} is larger than the limit` +
        (upload ? ` of ${formatBytes(upload.max_bytes)}` : '') + '. Save it smaller (fewer ' +
        'pixels or a JPEG) and try again.';
    case 'image_too_large':
      return `${image} has more pixels than the limit` +
        (upload ? ` of ${formatMegapixels(upload.max_pixels)}` : '') + '. Scale it down and ' +
        'try again.';
    case 'invalid_argument':
      return `A setting was refused: ${detailOf(problem)}. Change it and try again.`;
    case 'unauthenticated':
      return 'The service needs a valid API key. Enter the key you were given in the API key ' +
        'field and try again.';
    case 'queue_full':
      return 'The service is busy: its queue is full. Try again' +
        (problem.retry_after ? ` in about ${problem.retry_after} seconds.` : ' in a minute.');
    case 'unavailable':
      return 'The service cannot take this right now (it is starting, shutting down or busy). ' +
        'Try again in a minute.';
    case 'not_found':
      return 'This job no longer exists: it was deleted, or it expired after the retention ' +
        'time. Submit the images again.';
    case 'interrupted':
      return 'The job was interrupted by server restarts and was not retried. Submit it again.';
    case 'canceled':
      return 'The job was canceled. Submit it again when you are ready.';
    case 'asset_missing':
      return 'The service is not completely set up (a model file is missing). Ask its ' +
        'operator to run deploy/setup.sh.';
    case 'network':
      return 'The service cannot be reached. Check that it is running and your connection ' +
        'works, then reload the page.';
    case 'bad_request':
    case 'unsupported_media_type':
      return 'The service could not read the request. Reload the page and try again.';
    default:
      return 'Something went wrong on the server' +
        (detailOf(problem) ? ` (${detailOf(problem)})` : '') + '. Try again; if it happens again, ' +
        'report it with the job id.';
  }
}
