# Development on a one-node cluster (kind, minikube, k3s): one serving replica and no
# autoscaler, no TLS or tokens, small requests, a ReadWriteOnce model volume (what a
# one-node cluster's default storage class offers; both pods land on that node).
#   kubectl apply -k deploy/overlays/dev
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
patches:
  - path: serving.yaml
  - path: trainer.yaml
  - path: no-hpa.yaml
  - target: {kind: PersistentVolumeClaim, name: lprnet-models}
    patch: |-
      - op: replace
        path: /spec/accessModes
        value: ["ReadWriteOnce"]
      - op: replace
        path: /spec/resources/requests/storage
        value: 2Gi
