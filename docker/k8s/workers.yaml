# Sim workers: scale with `kubectl scale deployment ephe-workers --replicas=N`. They find the
# experiment by name; create it once with the Job below (idempotent: it reuses an unfinished one).
apiVersion: batch/v1
kind: Job
metadata:
  name: ephe-create-experiment
spec:
  backoffLimit: 10
  template:
    spec:
      restartPolicy: OnFailure
      securityContext: {runAsUser: 10001, runAsNonRoot: true}
      containers:
        - name: create
          image: ghcr.io/ephe-lab/ephe-lab:0.1.0
          imagePullPolicy: IfNotPresent
          command: ["ephe-agent", "create", "--task", "cartpole", "--method", "ephe-ab-mean", "--name", "k8s demo", "--server", "http://ephe-server:8000"]
          env:
            - name: EPHE_TOKEN
              valueFrom: {secretKeyRef: {name: ephe-token, key: token}}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: ephe-workers
spec:
  replicas: 4
  selector:
    matchLabels: {app: ephe-worker}
  template:
    metadata:
      labels: {app: ephe-worker}
    spec:
      securityContext: {runAsUser: 10001, runAsNonRoot: true}
      terminationGracePeriodSeconds: 60
      containers:
        - name: worker
          image: ghcr.io/ephe-lab/ephe-lab:0.1.0
          imagePullPolicy: IfNotPresent
          command: ["ephe-agent", "sim", "--name", "k8s demo", "--server", "http://ephe-server:8000", "--quiet"]
          env:
            - name: EPHE_TOKEN
              valueFrom: {secretKeyRef: {name: ephe-token, key: token}}
            - {name: OPENBLAS_NUM_THREADS, value: "1"}
          resources:
            requests: {cpu: "1", memory: 256Mi}
