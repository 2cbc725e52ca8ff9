# KEDA (https://keda.sh, installed in the cluster separately) scales the workers on the queue:
# replicas = ceil(queued jobs / targetQueryValue), between minReplicaCount and maxReplicaCount.
# The scaler reads the store URL from the worker container's PORTRAIT3D_STORE (the Secret).
#
# Only queued jobs count, so when workers have claimed the queue it reads 0 while they still
# compute; scale-down waits out the HPA's stabilisation window (300 s by default), longer than a
# job (~50 s at the default preset), and a worker stopped anyway finishes its job within its
# shutdown grace or requeues it.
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
        query: "SELECT count(*) FROM jobs WHERE state = 'queued'"
        # One worker per 2 queued jobs (replicas = ceil(queued / 2)), up to maxReplicaCount.
        targetQueryValue: "2"
