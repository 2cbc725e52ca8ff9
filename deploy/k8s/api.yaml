# API replicas: `portrait3d serve --workers 0` accepts, lists, streams and serves jobs and runs
# none (the workers of worker.yaml do). Any replica answers for any job: records, events and files
# are in PostgreSQL, so the pods share no volume.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: portrait3d-api
  labels:
    app.kubernetes.io/name: portrait3d
    app.kubernetes.io/component: api
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: portrait3d
      app.kubernetes.io/component: api
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: portrait3d
        app.kubernetes.io/component: api
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      automountServiceAccountToken: false
      # The image's user (Dockerfile: useradd --uid 10001).
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # preStop (5 s, so the Service stops sending new requests) + the image's
      # PORTRAIT3D_SHUTDOWN_GRACE (8s) + time to exit.
      terminationGracePeriodSeconds: 20
      containers:
        - name: api
          image: portrait3d:latest
          imagePullPolicy: IfNotPresent
          args: ["serve", "--workers", "0"]
          env:
            - name: PORTRAIT3D_STORE
              valueFrom:
                secretKeyRef:
                  name: portrait3d-store
                  key: store-url
          ports:
            - name: http
              containerPort: 8080
          # As the image's HEALTHCHECK, up to 120 s to start.
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 5
            timeoutSeconds: 5
            failureThreshold: 30
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          # Not ready while the store is unreachable or the process drains.
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          lifecycle:
            preStop:
              exec:
                command: ["sleep", "5"]
          # An API replica loads no models: the one-process server idles at ~250 MiB resident
          # with them loaded, an upper bound here. The limit leaves room for concurrent uploads
          # (each up to --max-upload-bytes, default 16 MiB) and downloads.
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/portrait3d/data
      volumes:
        # The image's VOLUME (PORTRAIT3D_DATA_DIR): scratch only in this mode.
        - name: data
          emptyDir:
            sizeLimit: 1Gi
---
apiVersion: v1
kind: Service
metadata:
  name: portrait3d-api
  labels:
    app.kubernetes.io/name: portrait3d
    app.kubernetes.io/component: api
spec:
  selector:
    app.kubernetes.io/name: portrait3d
    app.kubernetes.io/component: api
  ports:
    - name: http
      port: 80
      targetPort: http
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: portrait3d-api
  labels:
    app.kubernetes.io/name: portrait3d
    app.kubernetes.io/component: api
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: portrait3d
      app.kubernetes.io/component: api
