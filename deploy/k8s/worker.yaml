# Workers: `portrait3d worker` claims queued jobs from PostgreSQL and runs them; no HTTP API, only
# /healthz, /readyz and /metrics on its health port. worker-autoscaling.yaml sets the replica
# count from the queue (so spec.replicas is left to it here).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: portrait3d-worker
  labels:
    app.kubernetes.io/name: portrait3d
    app.kubernetes.io/component: worker
spec:
  selector:
    matchLabels:
      app.kubernetes.io/name: portrait3d
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: portrait3d
        app.kubernetes.io/component: worker
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8081"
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
      # On SIGTERM a running job gets PORTRAIT3D_SHUTDOWN_GRACE (60s, several default jobs: one
      # takes ~14 s) to finish before it is requeued; then 15 s more to requeue and exit.
      terminationGracePeriodSeconds: 75
      containers:
        - name: worker
          image: portrait3d:latest
          imagePullPolicy: IfNotPresent
          args: ["worker"]
          env:
            - name: PORTRAIT3D_STORE
              valueFrom:
                secretKeyRef:
                  name: portrait3d-store
                  key: store-url
            # One job at a time on 2 compute threads, matching the requests below. Set
            # explicitly: the defaults count the cores the process may run on, which in a pod
            # are the node's, not its CPU limit.
            - name: PORTRAIT3D_WORKERS
              value: "1"
            - name: PORTRAIT3D_WORKER_THREADS
              value: "2"
            - name: PORTRAIT3D_HEALTH_HOST
              value: 0.0.0.0
            - name: PORTRAIT3D_HEALTH_PORT
              value: "8081"
            - name: PORTRAIT3D_SHUTDOWN_GRACE
              value: 60s
          ports:
            - name: health
              containerPort: 8081
          # Loading and verifying the models comes first: up to 150 s to start.
          startupProbe:
            httpGet:
              path: /healthz
              port: health
            periodSeconds: 5
            timeoutSeconds: 5
            failureThreshold: 30
          livenessProbe:
            httpGet:
              path: /healthz
              port: health
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          readinessProbe:
            httpGet:
              path: /readyz
              port: health
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 2
          # A default-preset job peaks at ~720 MiB resident and keeps 2 cores busy for ~14 s
          # (fast preset: 510 MiB; README's preset table, from `portrait3d bench`). The memory
          # limit also covers a `high` job (1.52 GiB), which would otherwise be OOM-killed and
          # retried until it fails.
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/portrait3d/data
      volumes:
        # The image's VOLUME (PORTRAIT3D_DATA_DIR): a running job's scratch files.
        - name: data
          emptyDir:
            sizeLimit: 2Gi
