# The portrait3d service on Debian 12, in two stages. The build stage installs and builds
# everything with deploy/setup.sh, the same script the README runs, so the container and a bare
# machine cannot drift apart. The final stage, the image, holds only what runs: the runtime
# packages of the libraries the binary links (deploy/runtime-packages.txt), the binary, the web
# app, the model assets and the translation model; no compiler, -dev packages, Node.js or
# sources. tests/server/dockerfile_test.cc and tests/node/deploy_manifests_check.mjs check this
# file statically; deploy/container_test.sh builds it with podman and runs the image.
FROM debian:12 AS build

ENV DEBIAN_FRONTEND=noninteractive
WORKDIR /opt/portrait3d

# Debian packages in their own layer (from deploy/packages.txt), so a code change does not
# reinstall them.
COPY deploy/ deploy/
RUN deploy/install_packages.sh deploy/packages.txt && rm -rf /var/lib/apt/lists/*

# Model assets and the build: the whole set-up, as on a fresh machine. A build host whose egress
# passes a TLS-inspecting proxy (the project's machines) lends its extra CA certificates to the
# set-up's npm downloads as the secret extra-ca (`--secret id=extra-ca,src=FILE`, as
# deploy/container_test.sh does): mounted for this step only, in no layer; optional.
COPY . .
RUN --mount=type=secret,id=extra-ca \
    if [ -s /run/secrets/extra-ca ]; then export NODE_EXTRA_CA_CERTS=/run/secrets/extra-ca; fi \
 && deploy/setup.sh && rm -rf .deps/npm
# The binary without its symbol table: Release builds carry no debug information and nothing
# symbolises backtraces, so it only took room in the image.
RUN strip --strip-unneeded build/portrait3d

FROM debian:12

WORKDIR /opt/portrait3d

# Runtime packages only, in their own layer as above; the list and the script are dropped after.
# dpkg leaves out their documentation (but the copyright files), manual pages and translations:
# nothing in a service reads them. Also libdlib-data's models (95 MiB), which libdlib19.1 pulls
# in: the one the service uses is in assets/, copied and checksummed by the set-up.
COPY deploy/common.sh deploy/install_packages.sh deploy/runtime-packages.txt deploy/
RUN printf '%s\n' 'path-exclude=/usr/share/doc/*' 'path-include=/usr/share/doc/*/copyright' \
      'path-exclude=/usr/share/man/*' 'path-exclude=/usr/share/info/*' \
      'path-exclude=/usr/share/locale/*' 'path-exclude=/usr/share/dlib/*' \
      >/etc/dpkg/dpkg.cfg.d/portrait3d-excludes \
 && deploy/install_packages.sh --no-node deploy/runtime-packages.txt \
 && rm -rf deploy /var/lib/apt/lists/*

# Where the binary looks for them (pipeline/core/assets.cc install_dir): web/ beside it, models/
# above it, and the assets at PORTRAIT3D_ASSETS_DIR.
COPY --from=build /opt/portrait3d/build/portrait3d build/portrait3d
COPY --from=build /opt/portrait3d/build/web build/web
COPY --from=build /opt/portrait3d/models models
COPY --from=build /opt/portrait3d/assets assets

# Run as an unprivileged user; jobs and files live in a volume.
RUN groupadd --system --gid 10001 portrait3d \
 && useradd --system --uid 10001 --gid 10001 --create-home --home-dir /var/lib/portrait3d portrait3d \
 && mkdir -p /var/lib/portrait3d/data && chown -R portrait3d:portrait3d /var/lib/portrait3d
USER portrait3d

# Every setting is an environment variable (`portrait3d serve --help` and `portrait3d worker
# --help` list them). The grace period stays under `docker stop`'s default 10 s so running jobs
# are requeued, not killed. The same image runs `worker` (distributed mode): its health
# endpoints listen on PORTRAIT3D_HEALTH_PORT.
ENV PORTRAIT3D_HOST=0.0.0.0 \
    PORTRAIT3D_PORT=8080 \
    PORTRAIT3D_HEALTH_HOST=0.0.0.0 \
    PORTRAIT3D_HEALTH_PORT=8081 \
    PORTRAIT3D_DATA_DIR=/var/lib/portrait3d/data \
    PORTRAIT3D_ASSETS_DIR=/opt/portrait3d/assets \
    PORTRAIT3D_SHUTDOWN_GRACE=8s
VOLUME ["/var/lib/portrait3d/data"]
EXPOSE 8080

# bash's /dev/tcp needs no extra package (the image has no curl). The API's port, or a worker's
# health port when the container runs `worker`.
HEALTHCHECK --interval=30s --timeout=5s --start-period=120s --retries=3 \
  CMD ["bash", "-c", "for port in 8080 8081; do (exec 3<>/dev/tcp/127.0.0.1/$port && printf 'GET /healthz HTTP/1.0\\r\\n\\r\\n' >&3 && head -n 1 <&3 | grep -q ' 200 ') 2>/dev/null && exit 0; done; exit 1"]

STOPSIGNAL SIGTERM
ENTRYPOINT ["/opt/portrait3d/build/portrait3d"]
CMD ["serve"]
