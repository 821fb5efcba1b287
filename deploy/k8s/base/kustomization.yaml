# The plaintext base: a stateless gRPC service (Deployment) behind two Services (ClusterIP
# `graspd` for L4 clients, headless `graspd-headless` for client-side round_robin) and a third for
# the scraper (`graspd-metrics`), a NetworkPolicy (the metrics port for Prometheus only), an HPA on
# CPU, a PDB, and the hands directory as a generated ConfigMap (../hands).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization

resources:
  - serviceaccount.yaml
  - deployment.yaml
  - service.yaml
  - networkpolicy.yaml
  - hpa.yaml
  - pdb.yaml
  - ../hands

# Added to every object and pod template, but NOT to selectors (selectors are immutable; they are
# spelled out in each object: app.kubernetes.io/name=graspd, app.kubernetes.io/component=server).
labels:
  - pairs:
      app.kubernetes.io/part-of: graspplan
    includeSelectors: false
    includeTemplates: true

# The image as deploy/build-image.sh names it on the machine that built it. A cluster pulls from a
# registry: overlays/registry sets that image (kustomize `images:`), as any overlay of yours may.
images:
  - name: localhost/graspplan/graspd
    newTag: latest
