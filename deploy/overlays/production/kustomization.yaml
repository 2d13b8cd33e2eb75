# Production: TLS and bearer tokens from Secrets (create them first:
#   kubectl create secret tls lprnet-tls --cert=server.pem --key=server.key
#   kubectl create secret generic lprnet-tokens --from-file=tokens=./tokens)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
patches:
  - path: secure.yaml
    target: {kind: Deployment}
