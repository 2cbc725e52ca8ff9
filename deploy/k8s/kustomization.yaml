# kubectl apply -k deploy/k8s    (add -n NAMESPACE, or set `namespace:` here)
# The worker autoscaling needs KEDA in the cluster; without it leave worker-autoscaling.yaml out
# and set spec.replicas in worker.yaml.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - secret.yaml
  - postgres.yaml
  - api.yaml
  - worker.yaml
  - worker-autoscaling.yaml
# Built with `docker build -t portrait3d .`; push it to a registry the cluster can pull from and
# set newName (e.g. registry.example.com/portrait3d) and newTag here.
images:
  - name: portrait3d
    newTag: latest
