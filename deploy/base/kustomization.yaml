# lprnet on Kubernetes: stateless serving replicas (autoscaled) behind a headless Service for
# client-side round robin, one trainer replica that owns the training queue, a shared model
# repository on a ReadWriteMany volume, and a batch Job for training from the command line.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: lprnet
resources:
  - models-pvc.yaml
  - serving.yaml
  - serving-service.yaml
  - serving-hpa.yaml
  - trainer.yaml
  - trainer-service.yaml
images:
  - name: lprnet
    newName: lprnet
    newTag: latest
