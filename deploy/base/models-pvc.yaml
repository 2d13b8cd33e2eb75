# The model repository <root>/<name>/<version>/ plus the trainer's job state (.jobs/).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: lprnet-models
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 20Gi
