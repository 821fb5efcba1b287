# graspd on Kubernetes, plaintext: `kubectl apply -k deploy/k8s` (`kubectl kustomize deploy/k8s`
# prints it). With TLS and bearer tokens: overlays/tls (uses components/tls).
#   base/        Deployment, Services graspd + graspd-headless + graspd-metrics, NetworkPolicy, HPA,
#                PDB, ServiceAccount
#   hands/       the hands directory, made into the ConfigMap graspd-hands
#   components/  tls: the TLS + token flags, Secret mounts and exec probes;
#                prometheus-operator: a ServiceMonitor for graspd-metrics
#   overlays/    tls: an example that uses the tls component; registry: the image from a registry
#                (what a real cluster needs: the base's localhost/ image is only on the build machine)
#   examples/    a PlanGrasp request for the demo hand tri3 (graspctl plan ...)
# (The base lives in base/, not here, because kustomize refuses an overlay inside its base's
# directory.) Namespace: set `namespace:` in an overlay or use `kubectl -n`; nothing here is
# cluster-scoped or needs API access.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization

resources:
  - base
