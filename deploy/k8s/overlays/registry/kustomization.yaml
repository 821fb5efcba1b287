# Overlay: the base with graspd's image from a registry, which is what a real cluster needs (the
# base's localhost/graspplan/graspd:latest exists only on the machine that built it). Push the
# image (deploy/build-image.sh, then `podman push localhost/graspplan/graspd:<tag>
# REGISTRY/graspplan/graspd:<tag>`), set newName and newTag below (or `kustomize edit set image
# localhost/graspplan/graspd=REGISTRY/graspplan/graspd:TAG` here), then
# `kubectl apply -k deploy/k8s/overlays/registry`. A fixed tag (the image's git hash, or a
# digest: `digest: sha256:...` instead of newTag) keeps imagePullPolicy IfNotPresent right; with a
# moving tag such as latest set it to Always. With the Prometheus Operator, uncomment the
# component.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization

resources:
  - ../../base

# components:
#   - ../../components/prometheus-operator

images:
  - name: localhost/graspplan/graspd
    newName: registry.example.com/graspplan/graspd
    newTag: "0.1.0"
