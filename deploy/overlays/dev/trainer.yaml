# A small trainer.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: lprnet-trainer
spec:
  template:
    spec:
      containers:
        - name: lprnet-server
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {memory: 4Gi}
