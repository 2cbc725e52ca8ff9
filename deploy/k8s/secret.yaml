# The store URL every portrait3d pod reads as PORTRAIT3D_STORE, and the password the bundled
# PostgreSQL (postgres.yaml) is initialised with. EXAMPLE VALUES: replace both before use, e.g.
#   kubectl create secret generic portrait3d-store \
#     --from-literal=postgres-password="$PW" \
#     --from-literal=store-url="postgresql://portrait3d:$PW@portrait3d-postgres:5432/portrait3d" \
#     --dry-run=client -o yaml > secret.yaml
# with PW=$(openssl rand -hex 24) (the URL takes the password unescaped: keep it URL-safe).
#
# External database instead of the bundled one: point store-url at it, e.g.
#   postgresql://portrait3d:PASSWORD@db.example.internal:5432/portrait3d?sslmode=require
# and drop postgres.yaml from kustomization.yaml's resources (and the file). The program creates
# and migrates its schema itself; the role needs to own the database (or CREATE on its schema).
apiVersion: v1
kind: Secret
metadata:
  name: portrait3d-store
  labels:
    app.kubernetes.io/name: portrait3d
type: Opaque
stringData:
  postgres-password: not-a-real-password-change-me
  store-url: postgresql://portrait3d:not-a-real-password-change-me@portrait3d-postgres:5432/portrait3d
