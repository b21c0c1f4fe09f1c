# The learner: one replica (one SQLite writer), its file on a persistent volume.
apiVersion: v1
kind: Secret
metadata:
  name: ephe-token
type: Opaque
stringData:
  token: change-me-to-a-long-random-string
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: ephe-server
spec:
  serviceName: ephe-server
  replicas: 1
  selector:
    matchLabels: {app: ephe-server}
  template:
    metadata:
      labels: {app: ephe-server}
    spec:
      securityContext: {runAsUser: 10001, runAsNonRoot: true, fsGroup: 10001}
      terminationGracePeriodSeconds: 30
      containers:
        - name: server
          image: ghcr.io/ephe-lab/ephe-lab:0.1.0
          imagePullPolicy: IfNotPresent
          command: ["ephe-server", "--host", "0.0.0.0", "--port", "8000", "--db", "/data/ephe.sqlite3", "--allowed-host", "ephe-server"]
          env:
            - name: EPHE_TOKEN
              valueFrom: {secretKeyRef: {name: ephe-token, key: token}}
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
          volumeMounts: [{name: data, mountPath: /data}]
  volumeClaimTemplates:
    - metadata: {name: data}
      spec:
        accessModes: [ReadWriteOnce]
        resources: {requests: {storage: 10Gi}}
---
apiVersion: v1
kind: Service
metadata:
  name: ephe-server
spec:
  selector: {app: ephe-server}
  ports: [{port: 8000, targetPort: http, name: http}]
