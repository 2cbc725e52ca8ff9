openapi: 3.1.0
info:
  title: portrait3d
  version: 0.1.0
  summary: Exemplar-based 3D portrait stylization as a service.
  description: |
    Submit a content photo and a style artwork; a worker turns them into a stylized, textured
    3D face. Jobs are durable: they survive a restart of the server, even after `kill -9`.
    Queued jobs run after a restart; a job that was running is run again until it has been
    started `--max-attempts` times (default 2), then it fails with code `interrupted`.

    Every error is `application/problem+json` with a stable `code`. When API keys are
    configured, every route but `/healthz`, `/readyz`, `/v1/limits` and the web app's files
    (`/` and every path outside `/v1/` and `/metrics`) needs `Authorization: Bearer KEY`, and a
    job is visible only to the key that created it (others get 404).
servers:
  - url: http://127.0.0.1:8080
webhooks:
  jobEvent:
    post:
      summary: A job's event, sent to the job's `webhook`
      description: |
        Sent for each event of the job's `webhook_events_filter`, at least once: a call is
        retried until the receiver answers 2xx (exponential backoff with jitter, 1 s doubling
        to 10 min, for about an hour, then given up), so a receiver may see one event twice
        (same `webhook-id`). A job's calls come one at a time, in the order of its changes.
        Redirects are not followed; an answer must come within 10 s, and at most 4 KiB of it
        is read. Signed per the Standard Webhooks specification with each `--webhook-secret`:
        `webhook-signature` is `v1,` + base64(HMAC-SHA256(key, id + "." + timestamp + "." +
        body)) where key is the base64-decoded secret after `whsec_`; several secrets give
        several space-separated signatures. Reject a call whose timestamp is more than 5
        minutes off (any Standard Webhooks library does).
      parameters:
        - {name: webhook-id, in: header, required: true, description: 'The event; the same on every attempt.', schema: {type: string}}
        - {name: webhook-timestamp, in: header, required: true, description: Unix seconds of this attempt., schema: {type: string, pattern: '^[0-9]+$'}}
        - {name: webhook-signature, in: header, required: true, schema: {type: string, pattern: '^v1,[A-Za-z0-9+/=]+( v1,[A-Za-z0-9+/=]+)*$'}}
      requestBody:
        required: true
        description: The job as `GET /v1/jobs/{id}` returned it right after the event.
        content:
          application/json:
            schema: {$ref: '#/components/schemas/Job'}
      responses:
        '200': {description: Any 2xx ends the delivery; anything else is retried.}
security:
  - {}
  - bearer: []
paths:
  /:
    get:
      operationId: webApp
      summary: The web app (its files are every path outside /v1/ and /metrics)
      description: |
        A page to submit, watch, view and download jobs, served from files the set-up installs
        beside the executable (`--web-dir`), with `Content-Security-Policy` (same origin only),
        a strong `ETag` and `Cache-Control: no-cache` (files under `/vendor/` carry their
        version in their name and are `immutable`).
      security: [{}]
      responses:
        '200':
          description: The page.
          headers:
            Content-Security-Policy: {schema: {type: string}, required: true}
            ETag: {schema: {type: string}, required: true}
          content:
            text/html:
              schema: {type: string}
        '304': {$ref: '#/components/responses/NotModified'}
        '404': {$ref: '#/components/responses/Problem'}
  /v1/limits:
    get:
      operationId: getLimits
      summary: What a submission form needs to know before it has a key
      description: |
        Whether an API key is required, the limits every uploaded image is checked against, and
        each user-facing parameter's default and range. Needs no key.
      security: [{}]
      responses:
        '200':
          description: The limits.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Limits'}
  /v1/jobs:
    post:
      operationId: createJob
      summary: Submit a job
      description: |
        Images are identified from their bytes (JPEG, PNG or WebP), never from the file name
        or the declared type. The pixel count is checked from the header before decoding.

        An optional `driving` video (MP4, MOV or WebM, also identified from its bytes) animates
        the result (reenactment): `model.glb` then carries morph targets and the animations
        `reenactment` and `expression:NAME`, and the job also publishes `reenactment.webm` and
        `rig.json`. The video is decoded whole at upload under the limits of `GET /v1/limits`
        (`video`): over `max_bytes`, `max_seconds`, `max_frames` or `max_pixels` answers 413
        `video_too_large`, a file that is not a video or cannot be decoded 422 `invalid_video`,
        both with `field` driving. A video in which no frame shows a face fails the job with
        `no_face`; frames without a face are skipped and counted in `result.json`.

        With `Prefer: wait=N` (RFC 7240, N seconds, at most 60) the request waits for the job:
        `201` with the ended job (succeeded, failed or canceled) when it ends within N seconds,
        else the usual `202` with the job as it is then. Both carry `Preference-Applied:
        wait=N` (N cut to 60). While half of the server's HTTP threads are already waiting the
        preference is not applied and the answer comes at once. A malformed preference is
        ignored.
      parameters:
        - name: Idempotency-Key
          in: header
          required: false
          description: A retried POST with the same key (and API key) returns the same job.
          schema: {type: string, minLength: 1, maxLength: 255, pattern: '^[\x21-\x7e]+$'}
        - name: Prefer
          in: header
          required: false
          description: '`wait=N`: answer when the job ends, waiting at most N seconds (N <= 60).'
          schema: {type: string, examples: ['wait=30']}
      requestBody:
        required: true
        content:
          multipart/form-data:
            schema:
              type: object
              required: [content, style]
              properties:
                content: {type: string, contentMediaType: application/octet-stream, description: The photo (JPEG, PNG or WebP).}
                style: {type: string, contentMediaType: application/octet-stream, description: The artwork (JPEG, PNG or WebP).}
                params: {$ref: '#/components/schemas/JobParams'}
                driving: {type: string, contentMediaType: application/octet-stream, description: 'Optional: a driving video (MP4, MOV or WebM) that animates the result.'}
            encoding:
              params: {contentType: application/json}
      responses:
        '201':
          description: 'Prefer: wait=N and the job ended within N seconds: the ended job.'
          headers:
            Location: {description: The job's URL., required: true, schema: {type: string}}
            Preference-Applied: {description: The wait that was applied., required: true, schema: {type: string, pattern: '^wait=[0-9]+$'}}
            Idempotent-Replayed: {description: '"true" when an earlier job was returned.', schema: {type: string, const: 'true'}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '202':
          description: Accepted (or, with a reused Idempotency-Key, the earlier job).
          headers:
            Location: {description: The job's URL., required: true, schema: {type: string}}
            Preference-Applied: {description: 'With Prefer: wait=N, the wait that was applied (the job had not ended by then).', schema: {type: string, pattern: '^wait=[0-9]+$'}}
            Idempotent-Replayed: {description: '"true" when an earlier job was returned.', schema: {type: string, const: 'true'}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '400': {$ref: '#/components/responses/Problem'}
        '401': {$ref: '#/components/responses/Problem'}
        '413': {$ref: '#/components/responses/Problem'}
        '415': {$ref: '#/components/responses/Problem'}
        '422': {$ref: '#/components/responses/Problem'}
        '429':
          description: The queue is full (code queue_full).
          headers:
            Retry-After: {description: Seconds to wait., required: true, schema: {type: integer, minimum: 1}}
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '503': {$ref: '#/components/responses/Problem'}
    get:
      operationId: listJobs
      summary: List jobs, newest first
      parameters:
        - {name: state, in: query, schema: {$ref: '#/components/schemas/JobState'}}
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 100, default: 20}}
        - {name: cursor, in: query, description: next_cursor of the previous page., schema: {type: string}}
      responses:
        '200':
          description: One page of jobs.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/JobList'}
        '401': {$ref: '#/components/responses/Problem'}
        '422': {$ref: '#/components/responses/Problem'}
  /v1/jobs/{id}:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      operationId: getJob
      summary: A job's state, progress, timings, error and artifacts
      responses:
        '200':
          description: The job.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '401': {$ref: '#/components/responses/Problem'}
        '404': {$ref: '#/components/responses/Problem'}
    delete:
      operationId: deleteJob
      summary: Cancel a job, or delete a finished one
      description: |
        A queued job is canceled at once (200). A running job is asked to stop (202) and becomes
        `canceled` within a few seconds. Files of canceled jobs are deleted. A finished job is
        deleted with its files (204).
      responses:
        '200':
          description: The queued job, now canceled.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '202':
          description: >-
            The stop was asked for. The body is the job as it is now: running with
            cancel_requested true, or already canceled when its worker stopped before the reply.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '204': {description: The finished job and its files were deleted.}
        '401': {$ref: '#/components/responses/Problem'}
        '404': {$ref: '#/components/responses/Problem'}
  /v1/jobs/{id}/animations:
    parameters:
      - $ref: '#/components/parameters/JobId'
    post:
      operationId: animateJob
      summary: Animate a finished stylization again by another driving video
      description: |
        Creates a job of kind `animation` whose `parent` is `{id}`: it starts from the parent's
        `rig.json` and `texture.png` (copied when the animation is accepted, so deleting the
        parent later does not affect it) and skips the texture stage. It publishes
        `model.glb` (the parent's mesh and texture with the new motion), `reenactment.webm`
        and `animation.json`. `{id}` must be a succeeded stylization visible to the caller:
        unknown (or another key's) is 404, one that has not succeeded (queued, running,
        failed, canceled) is 409 `conflict`, an animation job or a job without `rig.json` is
        422 `invalid_argument`. The video is checked as for `POST /v1/jobs`. Idempotency-Key,
        `Prefer: wait` and the queue's limit (429) work as they do there; the job takes the
        parent's `params` without its webhook.
      parameters:
        - name: Idempotency-Key
          in: header
          required: false
          description: A retried POST with the same key (and API key) returns the same job.
          schema: {type: string, minLength: 1, maxLength: 255, pattern: '^[\x21-\x7e]+$'}
        - name: Prefer
          in: header
          required: false
          description: '`wait=N`: answer when the job ends, waiting at most N seconds (N <= 60).'
          schema: {type: string, examples: ['wait=30']}
      requestBody:
        required: true
        content:
          multipart/form-data:
            schema:
              type: object
              required: [driving]
              additionalProperties: false
              properties:
                driving: {type: string, contentMediaType: application/octet-stream, description: The driving video (MP4, MOV or WebM).}
      responses:
        '201':
          description: 'Prefer: wait=N and the job ended within N seconds: the ended job.'
          headers:
            Location: {description: The job's URL., required: true, schema: {type: string}}
            Preference-Applied: {description: The wait that was applied., required: true, schema: {type: string, pattern: '^wait=[0-9]+$'}}
            Idempotent-Replayed: {description: '"true" when an earlier job was returned.', schema: {type: string, const: 'true'}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '202':
          description: Accepted (or, with a reused Idempotency-Key, the earlier job).
          headers:
            Location: {description: The new job's URL., required: true, schema: {type: string}}
            Preference-Applied: {description: 'With Prefer: wait=N, the wait that was applied (the job had not ended by then).', schema: {type: string, pattern: '^wait=[0-9]+$'}}
            Idempotent-Replayed: {description: '"true" when an earlier job was returned.', schema: {type: string, const: 'true'}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '400': {$ref: '#/components/responses/Problem'}
        '401': {$ref: '#/components/responses/Problem'}
        '404': {$ref: '#/components/responses/Problem'}
        '409': {$ref: '#/components/responses/Problem'}
        '413': {$ref: '#/components/responses/Problem'}
        '415': {$ref: '#/components/responses/Problem'}
        '422': {$ref: '#/components/responses/Problem'}
        '429':
          description: The queue is full (code queue_full).
          headers:
            Retry-After: {description: Seconds to wait., required: true, schema: {type: integer, minimum: 1}}
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '503': {$ref: '#/components/responses/Problem'}
  /v1/jobs/{id}/events:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      operationId: jobEvents
      summary: Server-Sent Events with the job's state and progress until it ends
      description: |
        Each event is `event: state` (the state changed) or `event: progress` (progress or
        the job's live pictures changed), with the job resource as JSON in `data` and the job's
        version in `id` (it grows with every change of the job, on every replica). The stream
        ends after the job reaches a final state. Comment lines (`: keep-alive`) keep idle
        streams open. A client that reconnects, to this server or to another replica of the
        same store, sends the last id it saw as `Last-Event-ID` and gets only what is newer
        (an id that is not a number is ignored: the current job comes at once).
      parameters:
        - name: Last-Event-ID
          in: header
          required: false
          description: The id of the last event received; the snapshot it names is not sent again.
          schema: {type: string}
      responses:
        '200':
          description: The event stream.
          content:
            text/event-stream:
              schema: {type: string}
        '401': {$ref: '#/components/responses/Problem'}
        '404': {$ref: '#/components/responses/Problem'}
        '503': {$ref: '#/components/responses/Problem'}
  /v1/jobs/{id}/artifacts/{name}:
    parameters:
      - $ref: '#/components/parameters/JobId'
      - name: name
        in: path
        required: true
        schema: {type: string, enum: [model.glb, texture.png, texture_content.png, views.png, portrait.png, portrait.glb, portrait_views.png, result.json, landmarks.json, preview.png, landmarks_content.png, landmarks_style.png, rig.json, reenactment.webm, animation.json]}
      - $ref: '#/components/parameters/IfNoneMatch'
      - $ref: '#/components/parameters/Range'
    get:
      operationId: getArtifact
      summary: Download an artifact of a succeeded job, or a live picture of a running one
      description: |
        While a job runs, the pictures its `live.pictures` list (`landmarks_content.png`,
        `landmarks_style.png` once the geometry is done, then `preview.png`, a frontal render of
        the texture replaced every few iterations) are served with `Cache-Control: private,
        no-cache` and an `ETag` of the bytes sent. Once the job has succeeded they are
        artifacts like the others.

        With a driving video: `reenactment.webm` (VP8; each frame the driving frame on the
        left and the stylized head with its pose and expression on the right), `model.glb`
        with morph targets and animations, and `result.json`'s `reenactment` (frames, frames
        without a face, fps, the morph targets' names). Every stylization has `rig.json`, what
        an animation starts from. An animation job has `model.glb`, `reenactment.webm` and
        `animation.json` (its `reenactment` record).
      responses:
        '200': {$ref: '#/components/responses/Artifact'}
        '206': {$ref: '#/components/responses/PartialArtifact'}
        '304': {$ref: '#/components/responses/NotModified'}
        '401': {$ref: '#/components/responses/Problem'}
        '404': {$ref: '#/components/responses/Problem'}
  /v1/jobs/{id}/artifacts/views/{view}:
    parameters:
      - $ref: '#/components/parameters/JobId'
      - name: view
        in: path
        required: true
        description: A rendered view, e.g. 0.png.
        schema: {type: string, pattern: '^(0|[1-9][0-9]{0,2})\.png$'}
      - $ref: '#/components/parameters/IfNoneMatch'
      - $ref: '#/components/parameters/Range'
    get:
      operationId: getView
      summary: Download one rendered view of a succeeded job
      responses:
        '200': {$ref: '#/components/responses/Artifact'}
        '206': {$ref: '#/components/responses/PartialArtifact'}
        '304': {$ref: '#/components/responses/NotModified'}
        '401': {$ref: '#/components/responses/Problem'}
        '404': {$ref: '#/components/responses/Problem'}
  /healthz:
    get:
      operationId: healthz
      summary: The process is up
      security: [{}]
      responses:
        '200':
          description: Alive.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties: {status: {const: ok}}
  /readyz:
    get:
      operationId: readyz
      summary: Models are loaded and the job store is writable
      security: [{}]
      responses:
        '200':
          description: Ready for jobs.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties: {status: {const: ready}}
        '503': {$ref: '#/components/responses/Problem'}
  /metrics:
    get:
      operationId: metrics
      summary: Prometheus metrics
      description: |
        portrait3d_jobs{state}, portrait3d_queue_depth, portrait3d_workers_busy,
        portrait3d_stage_duration_seconds{stage} (histogram) and
        portrait3d_http_requests_total{route,method,status}.
      responses:
        '200':
          description: Prometheus text format 0.0.4.
          content:
            text/plain:
              schema: {type: string}
        '401': {$ref: '#/components/responses/Problem'}
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: Only when the server has API keys (--api-keys, --api-keys-file).
  parameters:
    JobId:
      name: id
      in: path
      required: true
      schema: {type: string, pattern: '^[0-9a-f]{32}$'}
    IfNoneMatch:
      name: If-None-Match
      in: header
      required: false
      description: An ETag from an earlier download; a match answers 304.
      schema: {type: string}
    Range:
      name: Range
      in: header
      required: false
      description: Byte ranges of an artifact (e.g. to resume a download); answered 206. Problems are always sent whole.
      schema: {type: string, example: 'bytes=0-1023'}
  responses:
    Problem:
      description: An error; see code.
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    Artifact:
      description: The file; its ETag is its content hash.
      headers:
        ETag: {required: true, schema: {type: string}}
      content:
        model/gltf-binary:
          schema: {type: string, contentMediaType: model/gltf-binary}
        image/png:
          schema: {type: string, contentMediaType: image/png}
        application/json:
          schema: {}
        video/webm:
          schema: {type: string, contentMediaType: video/webm}
    PartialArtifact:
      description: The requested bytes of the file (Range).
      headers:
        ETag: {required: true, schema: {type: string}}
        Content-Range: {required: true, schema: {type: string}}
      content:
        model/gltf-binary:
          schema: {type: string, contentMediaType: model/gltf-binary}
        image/png:
          schema: {type: string, contentMediaType: image/png}
        application/json:
          schema: {}
        video/webm:
          schema: {type: string, contentMediaType: video/webm}
    NotModified:
      description: The If-None-Match ETag matches.
      headers:
        ETag: {required: true, schema: {type: string}}
  schemas:
    JobState:
      type: string
      enum: [queued, running, succeeded, failed, canceled]
    Point:
      type: array
      prefixItems: [{type: number}, {type: number}]
      minItems: 2
      maxItems: 2
    Landmarks68:
      type: array
      description: 68 [x, y] points in image pixels (the iBUG 300-W order).
      items: {$ref: '#/components/schemas/Point'}
      minItems: 68
      maxItems: 68
    Box:
      type: array
      description: Face box [x, y, width, height] in image pixels.
      items: {type: number}
      minItems: 4
      maxItems: 4
    JobParams:
      type: object
      additionalProperties: false
      description: All optional; a field out of range answers 422 naming it in `field`.
      properties:
        preset: {type: string, enum: [fast, default, high], default: default}
        seed: {type: integer, minimum: 0, default: 0}
        style_weight: {type: number, minimum: 0, maximum: 10, default: 1}
        content_weight:
          type: number
          minimum: 0
          maximum: 10
          default: 1
          description: >-
            Likeness to the photo: the weight of the texture loss's content term and of its
            identity term (the person's face descriptor kept in near-frontal views). Higher
            keeps the person more recognisable and takes less of the artwork's style; lower the
            reverse. `portrait3d eval --likeness-sweep` measures the trade-off (README,
            "Likeness under strong styles").
        geometry_scale: {type: number, minimum: 0, maximum: 2, default: 1}
        likeness_floor:
          type: number
          minimum: 0
          maximum: 1
          default: 0.9
          description: >-
            The least share of the photo texture's likeness the stylized face keeps, by the
            face-descriptor cosine `result.json` scores it by (`scores.result.identity_cosine`
            against `scores.photo_texture.identity_cosine`). Where the style took more, the
            photo's brows, eyes, nose and mouth are blended back in, then, if need be, the rest
            of the face, by the least amount that meets the floor; `texture.likeness_floor` in
            `result.json` records the blend. 0 turns it off. About 0.3 s when it acts.
        portrait:
          type: boolean
          default: true
          description: >-
            Also make `portrait.png`: the whole photo (long side up to 1024 px, 512 at `fast`)
            warped as the face's shape changed, the stylized head drawn in at the photo's pose,
            and the whole picture stylized by the texture's loss (STROTSS) with `style_weight`
            and `content_weight`, so hair, clothes and background take the style with the face.
            About 5 s at `default`. A portrait that cannot be made never fails the job:
            `result.json` `portrait.skipped` says why.
        portrait_guide_weight:
          type: number
          minimum: 0
          maximum: 10
          default: 0.25
          description: >-
            How strongly the portrait's face keeps the stylized head drawn into it (a perceptual
            term towards it, paper section 6.4); 0 lets the whole-picture style repaint the face
            too, and the face's shape and likeness go with it. Above the default the head holds
            the rest of the picture back from the style.
        bust:
          type: boolean
          default: true
          description: >-
            Also make `portrait.glb`, a bust with hair and shoulders: the portrait's person (a
            matting network's matte) as one mesh, its depth the silhouette inflated and blended
            into the stylized face mesh's, its texture `portrait.png`, in the same canonical head
            pose as `model.glb`; and `portrait_views.png`, its views at the face's yaw and pitch
            set. Needs `portrait`. A bust that cannot be made (no person found) never fails the
            job: `result.json` `bust.skipped` says why.
        iterations: {type: integer, minimum: 1, maximum: 5000}
        view_size: {type: integer, minimum: 64, maximum: 1024}
        texture_size: {type: integer, minimum: 128, maximum: 4096, description: A power of two.}
        content_landmarks: {$ref: '#/components/schemas/Landmarks68'}
        style_landmarks: {$ref: '#/components/schemas/Landmarks68'}
        content_box: {$ref: '#/components/schemas/Box'}
        style_box: {$ref: '#/components/schemas/Box'}
        webhook:
          type: string
          format: uri
          maxLength: 2000
          description: |
            An http:// or https:// URL the service POSTs the job resource to on the events of
            `webhook_events_filter` (see `webhooks` below). Refused (422, `field` webhook) when
            the server has no `--webhook-secret`, and when the host is or resolves to a
            loopback, private, link-local or metadata address and is not in
            `--webhook-allow-hosts`. No user:password part, no fragment.
        webhook_events_filter:
          type: array
          minItems: 1
          uniqueItems: true
          items: {type: string, enum: [start, output, completed]}
          default: [output, completed]
          description: |
            Which events call the webhook (needs `webhook`): `start` when a worker starts the
            job, `output` on each new live picture, `completed` when it succeeds, fails or is
            canceled. Shown in the job in this order, without repeats.
    Artifact:
      type: object
      additionalProperties: false
      required: [name, href, media_type, size, etag]
      properties:
        name: {type: string, pattern: '^(model\.glb|texture\.png|texture_content\.png|views\.png|result\.json|landmarks\.json|preview\.png|landmarks_content\.png|landmarks_style\.png|rig\.json|reenactment\.webm|animation\.json|views/(0|[1-9][0-9]{0,2})\.png)$'}
        href: {type: string}
        media_type: {type: string, enum: [model/gltf-binary, image/png, application/json, video/webm]}
        size: {type: integer, minimum: 0}
        etag: {type: string}
    Job:
      type: object
      additionalProperties: false
      required: [id, kind, state, stage, progress, queue_position, attempts, cancel_requested,
                 created_at, started_at, finished_at, params, stage_seconds, error, artifacts, live,
                 links]
      properties:
        id: {type: string, pattern: '^[0-9a-f]{32}$'}
        kind:
          type: string
          enum: [stylize, animation]
          description: '`stylize` (POST /v1/jobs) or `animation` (POST /v1/jobs/{id}/animations).'
        parent: {type: string, pattern: '^[0-9a-f]{32}$', description: 'Only for an animation: the id of the stylization it animates.'}
        state: {$ref: '#/components/schemas/JobState'}
        stage: {type: string, description: 'Current or last stage, e.g. geometry, texture; empty before the first.'}
        progress: {type: number, minimum: 0, maximum: 1}
        queue_position: {type: [integer, 'null'], minimum: 0, description: 0 = next to run; null unless queued.}
        attempts: {type: integer, minimum: 0}
        cancel_requested: {type: boolean}
        created_at: {type: string, format: date-time}
        started_at: {type: [string, 'null'], format: date-time}
        finished_at: {type: [string, 'null'], format: date-time}
        params: {$ref: '#/components/schemas/JobParams'}
        stage_seconds:
          type: object
          description: Seconds per finished stage.
          additionalProperties: {type: number, minimum: 0}
        error:
          oneOf:
            - type: 'null'
            - type: object
              additionalProperties: false
              required: [code, message]
              properties:
                code: {$ref: '#/components/schemas/ErrorCode'}
                message: {type: string}
        artifacts:
          type: array
          description: Empty until the job has succeeded.
          items: {$ref: '#/components/schemas/Artifact'}
        live:
          description: While running, the pipeline's latest report; null otherwise.
          oneOf:
            - type: 'null'
            - type: object
              additionalProperties: false
              required: [step, steps, pictures_written, pictures]
              properties:
                step: {type: integer, minimum: 0, description: Iteration within the stage.}
                steps: {type: integer, minimum: 0, description: Iterations of the stage; 0 = unknown.}
                pictures_written:
                  type: integer
                  minimum: 0
                  description: Counts every write of a picture; fetch again when it changes.
                pictures:
                  type: array
                  items:
                    type: object
                    additionalProperties: false
                    required: [name, href]
                    properties:
                      name: {type: string, enum: [landmarks_content.png, landmarks_style.png, preview.png]}
                      href: {type: string, description: 'The artifact route with ?v= the write that last replaced this picture, so only a changed picture has a new URL.'}
        links:
          type: object
          additionalProperties: false
          required: [self, events]
          properties:
            self: {type: string}
            events: {type: string}
    Range:
      type: object
      additionalProperties: false
      required: [default, minimum, maximum]
      properties:
        default: {type: number}
        minimum: {type: number}
        maximum: {type: number}
    Limits:
      type: object
      additionalProperties: false
      required: [api_key_required, upload, video, params]
      properties:
        api_key_required: {type: boolean}
        video:
          type: object
          additionalProperties: false
          description: What a driving video may be (--max-video-bytes, --max-video-seconds, --max-video-frames, --max-video-pixels).
          required: [max_bytes, max_seconds, max_frames, max_pixels, media_types]
          properties:
            max_bytes: {type: integer, description: Largest file (413 video_too_large).}
            max_seconds: {type: number, description: Longest duration (413 video_too_large).}
            max_frames: {type: integer, description: Most frames (413 video_too_large).}
            max_pixels: {type: integer, description: Largest width x height of a frame (413 video_too_large).}
            media_types: {type: array, items: {type: string}}
        upload:
          type: object
          additionalProperties: false
          required: [max_bytes, max_pixels, min_side, media_types]
          properties:
            max_bytes: {type: integer, description: Largest image file (413 payload_too_large).}
            max_pixels: {type: integer, description: Largest width x height (413 image_too_large).}
            min_side: {type: integer, description: Smallest width or height (422 invalid_image).}
            media_types: {type: array, items: {type: string}}
        params:
          type: object
          additionalProperties: false
          required: [preset, seed, style_weight, content_weight, geometry_scale, likeness_floor,
                     portrait, portrait_guide_weight, bust, webhook, webhook_events_filter]
          properties:
            preset:
              type: object
              additionalProperties: false
              required: [default, choices]
              properties:
                default: {type: string}
                choices: {type: array, items: {type: string}}
            seed:
              type: object
              additionalProperties: false
              required: [default, minimum]
              properties:
                default: {type: integer}
                minimum: {type: integer}
            style_weight: {$ref: '#/components/schemas/Range'}
            content_weight: {$ref: '#/components/schemas/Range'}
            geometry_scale: {$ref: '#/components/schemas/Range'}
            likeness_floor: {$ref: '#/components/schemas/Range'}
            portrait:
              type: object
              additionalProperties: false
              required: [default, choices]
              properties:
                default: {type: boolean}
                choices: {type: array, items: {type: boolean}}
            portrait_guide_weight: {$ref: '#/components/schemas/Range'}
            bust:
              type: object
              additionalProperties: false
              required: [default, choices]
              properties:
                default: {type: boolean}
                choices: {type: array, items: {type: boolean}}
            webhook:
              type: object
              additionalProperties: false
              required: [default, format, schemes]
              properties:
                default: {type: 'null'}
                format: {const: uri}
                schemes: {type: array, items: {type: string, enum: [http, https]}}
            webhook_events_filter:
              type: object
              additionalProperties: false
              required: [default, choices]
              properties:
                default: {type: array, items: {type: string}}
                choices: {type: array, items: {type: string, enum: [start, output, completed]}}
    JobList:
      type: object
      additionalProperties: false
      required: [jobs, next_cursor]
      properties:
        jobs: {type: array, items: {$ref: '#/components/schemas/Job'}}
        next_cursor: {type: [string, 'null'], description: Pass as cursor for the next page; null on the last.}
    ErrorCode:
      type: string
      description: |
        Stable codes. HTTP statuses: invalid_argument, invalid_image, invalid_video, no_face,
        face_too_small 422; image_too_large, video_too_large, payload_too_large 413;
        unsupported_media_type 415; unauthenticated 401; not_found 404; conflict 409 (the job
        is not in a state that allows the request); queue_full 429; unavailable, asset_missing 503;
        internal 500; bad_request 400 (a request line, header or multipart body that cannot be
        parsed; other statuses httplib answers by itself keep their own). canceled and
        interrupted appear only in a job's error.
      enum: [invalid_argument, invalid_image, image_too_large, no_face, face_too_small,
             asset_missing, canceled, internal, not_found, unauthenticated, payload_too_large,
             unsupported_media_type, queue_full, unavailable, interrupted, bad_request,
             invalid_video, video_too_large, conflict]
    Problem:
      type: object
      description: RFC 9457 problem details.
      required: [type, title, status, code, detail]
      properties:
        type: {type: string}
        title: {type: string}
        status: {type: integer, minimum: 400, maximum: 599}
        code: {$ref: '#/components/schemas/ErrorCode'}
        detail: {type: string}
        field: {type: string, description: The parameter or form part to blame.}
