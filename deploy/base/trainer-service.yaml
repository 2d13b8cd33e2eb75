apiVersion: v1
kind: Service
metadata:
  name: lprnet-trainer
spec:
  selector: {app.kubernetes.io/name: lprnet-trainer}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
