# Headless: DNS returns every ready pod, and lprnet-client (dns:///lprnet:50051) balances
# round robin per call; an L7 gRPC proxy in front works as well.
apiVersion: v1
kind: Service
metadata:
  name: lprnet
spec:
  clusterIP: None
  selector: {app.kubernetes.io/name: lprnet}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
    - {name: metrics, port: 9090, targetPort: metrics}
