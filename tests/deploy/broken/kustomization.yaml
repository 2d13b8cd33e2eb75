# A deliberately broken overlay: deploy/check/check.js must refuse it (ctest
# Deploy.BrokenManifestsAreRefused) for a wrong type, a Service that selects nothing, an
# autoscaler aimed at a missing Deployment and a mount of an undeclared volume.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../../deploy/base
patches:
  - target: {kind: Deployment, name: lprnet}
    patch: |-
      - op: replace
        path: /spec/replicas
        value: two
      - op: add
        path: /spec/template/spec/containers/0/volumeMounts/-
        value: {name: scratch, mountPath: /scratch}
  - target: {kind: Service, name: lprnet-trainer}
    patch: |-
      - op: replace
        path: /spec/selector
        value: {app.kubernetes.io/name: lprnet-trainr}
  - target: {kind: HorizontalPodAutoscaler}
    patch: |-
      - op: replace
        path: /spec/scaleTargetRef/name
        value: lprnet-serving
