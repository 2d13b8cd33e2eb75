# Fine-tuning as a batch Job (kubectl apply -f deploy/training-job.yaml), for data already on a
# volume: writes a new version into the shared repository; make it the default afterwards with
# `lprnet-client --server lprnet-trainer:50051 set-default survey/2`.
apiVersion: batch/v1
kind: Job
metadata:
  name: lprnet-finetune-survey
spec:
  backoffLimit: 2     # a retried pod resumes from the checkpoint (--resume)
  template:
    spec:
      restartPolicy: OnFailure
      securityContext: {runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001}
      containers:
        - name: train
          image: lprnet
          command: ["lprnet", "train", "--data", "/data/survey.las",
                    "--init", "/usr/local/share/lprnet/models/default/5",
                    "--out", "/models/survey/2", "--resume", "--steps", "600"]
          resources:
            requests: {cpu: "4", memory: 8Gi}
          volumeMounts:
            - {name: models, mountPath: /models}
            - {name: data, mountPath: /data, readOnly: true}
      volumes:
        - name: models
          persistentVolumeClaim: {claimName: lprnet-models}
        - name: data
          persistentVolumeClaim: {claimName: survey-data}
