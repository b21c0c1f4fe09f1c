# The learner past one machine: a Deployment of server replicas on one PostgreSQL database,
# instead of server.yaml's one-replica SQLite StatefulSet (apply one of the two: both make the
# Service ephe-server that workers.yaml and the dashboard use). PostgreSQL here is a
# one-replica StatefulSet of the official image; a managed database (RDS, Cloud SQL, Azure
# Database) works the same: put its URL in the ephe-db Secret and leave out the last two
# documents. The ephe-token Secret is server.yaml's (apply that document, or make it).
apiVersion: v1
kind: Secret
metadata:
  name: ephe-db
type: Opaque
stringData:
  password: change-me-to-another-long-random-string
  # the same password; the servers read the URL (the database must keep synchronous_commit on)
  url: postgresql://ephe:change-me-to-another-long-random-string@ephe-postgres:5432/ephe
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: ephe-server
spec:
  replicas: 2
  selector:
    matchLabels: {app: ephe-server}
  template:
    metadata:
      labels: {app: ephe-server}
    spec:
      securityContext: {runAsUser: 10001, runAsNonRoot: true}
      terminationGracePeriodSeconds: 30
      containers:
        - name: server
          image: ghcr.io/ephe-lab/ephe-lab:0.1.0
          imagePullPolicy: IfNotPresent
          # --db comes from EPHE_DB: a URL with a password stays out of the pod's command line
          command: ["ephe-server", "--host", "0.0.0.0", "--port", "8000", "--allowed-host", "ephe-server"]
          env:
            - name: EPHE_TOKEN
              valueFrom: {secretKeyRef: {name: ephe-token, key: token}}
            - name: EPHE_DB
              valueFrom: {secretKeyRef: {name: ephe-db, key: url}}
          ports: [{containerPort: 8000, name: http}]
          readinessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {memory: 2Gi}
---
apiVersion: v1
kind: Service
metadata:
  name: ephe-server
spec:
  selector: {app: ephe-server}
  ports: [{port: 8000, targetPort: http, name: http}]
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: ephe-postgres
spec:
  serviceName: ephe-postgres
  replicas: 1
  selector:
    matchLabels: {app: ephe-postgres}
  template:
    metadata:
      labels: {app: ephe-postgres}
    spec:
      containers:
        - name: postgres
          image: docker.io/library/postgres:15
          imagePullPolicy: IfNotPresent
          # each server replica opens up to ~45 connections (docs/scaling.md)
          args: ["-c", "max_connections=400"]
          env:
            - {name: POSTGRES_USER, value: ephe}
            - {name: POSTGRES_DB, value: ephe}
            - name: POSTGRES_PASSWORD
              valueFrom: {secretKeyRef: {name: ephe-db, key: password}}
            - {name: PGDATA, value: /var/lib/postgresql/data/pgdata}
          ports: [{containerPort: 5432, name: postgres}]
          readinessProbe:
            exec: {command: ["pg_isready", "-U", "ephe", "-d", "ephe"]}
            periodSeconds: 5
          resources:
            requests: {cpu: "1", memory: 1Gi}
          volumeMounts: [{name: data, mountPath: /var/lib/postgresql/data}]
  volumeClaimTemplates:
    - metadata: {name: data}
      spec:
        accessModes: [ReadWriteOnce]
        resources: {requests: {storage: 20Gi}}
---
apiVersion: v1
kind: Service
metadata:
  name: ephe-postgres
spec:
  selector: {app: ephe-postgres}
  ports: [{port: 5432, targetPort: postgres, name: postgres}]
