# The one replica that accepts Train: it owns <root>/.jobs (job state and checkpoints), so a
# restarted pod resumes the running job. Recreate, never two at once.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: lprnet-trainer
spec:
  replicas: 1
  strategy: {type: Recreate}
  selector:
    matchLabels: {app.kubernetes.io/name: lprnet-trainer}
  template:
    metadata:
      labels: {app.kubernetes.io/name: lprnet-trainer}
    spec:
      terminationGracePeriodSeconds: 120
      securityContext: {runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001}
      containers:
        - name: lprnet-server
          image: lprnet
          args: ["--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:9090",
                 "--model-root", "/models", "--max-jobs", "4"]
          ports:
            - {name: grpc, containerPort: 50051}
            - {name: metrics, containerPort: 9090}
          readinessProbe:
            grpc: {port: 50051}
            periodSeconds: 5
          resources:
            requests: {cpu: "4", memory: 8Gi}
            limits: {memory: 16Gi}
          volumeMounts:
            - {name: models, mountPath: /models}
      volumes:
        - name: models
          persistentVolumeClaim: {claimName: lprnet-models}
