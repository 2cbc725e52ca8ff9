# PostgreSQL 15, one replica, for clusters without a managed database (see secret.yaml for an
# external one). It holds every job's record, queue entry, events and input and result files, so
# size its volume for the jobs that --retention keeps (default 7 days) times their inputs and
# artifacts.
apiVersion: v1
kind: Service
metadata:
  name: portrait3d-postgres
  labels:
    app.kubernetes.io/name: portrait3d
    app.kubernetes.io/component: postgres
spec:
  clusterIP: None   # headless: the StatefulSet's stable name portrait3d-postgres-0
  selector:
    app.kubernetes.io/name: portrait3d
    app.kubernetes.io/component: postgres
  ports:
    - name: postgres
      port: 5432
      targetPort: postgres
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: portrait3d-postgres
  labels:
    app.kubernetes.io/name: portrait3d
    app.kubernetes.io/component: postgres
spec:
  serviceName: portrait3d-postgres
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: portrait3d
      app.kubernetes.io/component: postgres
  template:
    metadata:
      labels:
        app.kubernetes.io/name: portrait3d
        app.kubernetes.io/component: postgres
    spec:
      automountServiceAccountToken: false
      # The postgres image's own user (uid 999) owns the data directory.
      securityContext:
        runAsNonRoot: true
        runAsUser: 999
        runAsGroup: 999
        fsGroup: 999
        seccompProfile:
          type: RuntimeDefault
      terminationGracePeriodSeconds: 60
      containers:
        - name: postgres
          image: postgres:15
          env:
            - name: POSTGRES_USER
              value: portrait3d
            - name: POSTGRES_DB
              value: portrait3d
            - name: POSTGRES_PASSWORD
              valueFrom:
                secretKeyRef:
                  name: portrait3d-store
                  key: postgres-password
            # A subdirectory: the volume's root may hold lost+found, which initdb refuses.
            - name: PGDATA
              value: /var/lib/postgresql/data/pgdata
          ports:
            - name: postgres
              containerPort: 5432
          readinessProbe:
            exec:
              command: ["pg_isready", "-U", "portrait3d", "-d", "portrait3d", "-h", "127.0.0.1"]
            periodSeconds: 5
            timeoutSeconds: 5
            failureThreshold: 3
          livenessProbe:
            exec:
              command: ["pg_isready", "-U", "portrait3d", "-d", "portrait3d", "-h", "127.0.0.1"]
            initialDelaySeconds: 30
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: pgdata
              mountPath: /var/lib/postgresql/data
  volumeClaimTemplates:
    - metadata:
        name: pgdata
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 20Gi
