# Appended to both Deployments: TLS and tokens on the gRPC port.
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --tls-cert=/etc/lprnet/tls/tls.crt
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --tls-key=/etc/lprnet/tls/tls.key
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --token-file=/etc/lprnet/tokens/tokens
- op: add
  path: /spec/template/spec/volumes/-
  value: {name: tls, secret: {secretName: lprnet-tls}}
- op: add
  path: /spec/template/spec/volumes/-
  value: {name: tokens, secret: {secretName: lprnet-tokens}}
- op: add
  path: /spec/template/spec/containers/0/volumeMounts/-
  value: {name: tls, mountPath: /etc/lprnet/tls, readOnly: true}
- op: add
  path: /spec/template/spec/containers/0/volumeMounts/-
  value: {name: tokens, mountPath: /etc/lprnet/tokens, readOnly: true}
