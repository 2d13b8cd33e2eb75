# One serving replica with small requests.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: lprnet
spec:
  replicas: 1
  template:
    spec:
      containers:
        - name: lprnet-server
          resources:
            requests: {cpu: 500m, memory: 1Gi}
            limits: {memory: 3Gi}
