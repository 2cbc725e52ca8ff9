# KEDA (https://keda.sh, installed in the cluster separately) scales the workers on the jobs that
# need one: replicas = ceil(count / targetQueryValue), between minReplicaCount and maxReplicaCount.
# The scaler reads the store URL from the worker container's PORTRAIT3D_STORE (the Secret).
#
# Queued and running jobs both count, one job per worker (worker.yaml: PORTRAIT3D_WORKERS=1):
# counting only queued ones read 0 as soon as the workers had claimed the queue, and after the
# HPA's stabilisation window (300 s) KEDA scaled the workers away while they computed (a `high`
# job runs ~14 min: killed, requeued, killed again). Finished jobs (succeeded, failed, canceled)
# need no worker and do not count.
#
# What this does not control: when the count drops by one, the ReplicaSet picks which pod goes,
# and it may pick a busy worker over an idle one. That worker finishes its job within its
# shutdown grace (60 s) or requeues it without using up an attempt, and the remaining idle worker
# takes it: that job starts over once per scale-down that picks its worker, and is not killed
# over and over.
apiVersion: keda.sh/v1alpha1
kind: ScaledObject
metadata:
  name: portrait3d-worker
  labels:
    app.kubernetes.io/name: portrait3d
    app.kubernetes.io/component: worker
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: portrait3d-worker
  # One warm worker: a cold start loads and verifies the models before its first job.
  minReplicaCount: 1
  maxReplicaCount: 10
  pollingInterval: 15
  cooldownPeriod: 300
  triggers:
    - type: postgresql
      metadata:
        connectionFromEnv: PORTRAIT3D_STORE
        # Run as written against a real store by tests/server/job_store_test.cc.
        query: "SELECT count(*) FROM jobs WHERE state IN ('queued', 'running')"
        # One worker per job that needs one (replicas = queued + running), up to maxReplicaCount.
        targetQueryValue: "1"
