# Example overlay: the base with TLS and bearer tokens (components/tls explains the probes).
# It expects four files beside this one, which are never committed (.gitignore):
#   tls.crt  tls.key  ca.crt   server certificate chain, its key, the CA that signed it (PEM);
#                              SANs: graspd, graspd-headless, and their .NAMESPACE.svc forms
#   tokens                     bearer tokens, one per line
# e.g. a throwaway self-made CA for a test cluster:
#   openssl req -x509 -newkey rsa:2048 -nodes -days 30 -subj /CN=graspd-ca -keyout ca.key -out ca.crt
#   openssl req -newkey rsa:2048 -nodes -subj /CN=graspd -keyout tls.key -out tls.csr
#   openssl x509 -req -in tls.csr -CA ca.crt -CAkey ca.key -CAcreateserial -days 30 -out tls.crt \
#     -extfile <(printf 'subjectAltName=DNS:graspd,DNS:graspd-headless,DNS:localhost,IP:127.0.0.1')
#   head -c 32 /dev/urandom | base64 > tokens
# then `kubectl apply -k deploy/k8s/overlays/tls`; clients: graspctl --server graspd:50051
# --tls-ca ca.crt --token-file MY_TOKEN_FILE ... Certificates from cert-manager instead: drop the
# graspd-tls generator below and let a Certificate with secretName graspd-tls make that Secret.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization

resources:
  - ../../base

components:
  - ../../components/tls

generatorOptions:
  labels:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
    app.kubernetes.io/part-of: graspplan

secretGenerator:
  - name: graspd-tls
    type: kubernetes.io/tls
    files:
      - tls.crt
      - tls.key
      - ca.crt
  - name: graspd-auth
    files:
      - tokens
