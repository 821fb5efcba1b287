# Component: a ServiceMonitor for the Prometheus Operator (monitoring.coreos.com/v1; needs its
# CRDs), scraping graspd-metrics' port every 15 s. Include it from an overlay (see
# overlays/registry). Without the Operator, Prometheus' kubernetes-pods job finds the pods by their
# prometheus.io/* annotations instead (base/deployment.yaml). The Operator's Prometheus must be
# allowed to select this ServiceMonitor (its serviceMonitorSelector / ...NamespaceSelector, often a
# `release:` label: add it under labels below) and its pods must carry
# app.kubernetes.io/name=prometheus for the base's NetworkPolicy to let them in.
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component

resources:
  - servicemonitor.yaml
