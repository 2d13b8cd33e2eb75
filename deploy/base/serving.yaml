# Serving replicas: weights resident, training refused, the repository mounted read-only; each
# re-reads <root>/DEFAULT every 10 s, so a version the trainer makes default reaches them all.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: lprnet
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: lprnet}
  template:
    metadata:
      labels: {app.kubernetes.io/name: lprnet}
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9090"
    spec:
      terminationGracePeriodSeconds: 60   # > --drain-seconds: in-flight registrations finish
      securityContext: {runAsNonRoot: true, runAsUser: 10001}
      containers:
        - name: lprnet-server
          image: lprnet
          args: ["--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:9090",
                 "--model-root", "/models", "--no-training", "--drain-seconds", "45",
                 "--max-concurrent", "2"]
          ports:
            - {name: grpc, containerPort: 50051}
            - {name: metrics, containerPort: 9090}
          readinessProbe:   # NOT_SERVING until the weights are loaded
            grpc: {port: 50051}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 50051}
            initialDelaySeconds: 30
            periodSeconds: 20
          resources:
            requests: {cpu: "2", memory: 4Gi}
            limits: {memory: 8Gi}
          volumeMounts:
            - {name: models, mountPath: /models, readOnly: true}
      volumes:
        - name: models
          persistentVolumeClaim: {claimName: lprnet-models}
