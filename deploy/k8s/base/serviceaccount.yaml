# graspd talks to nothing in the cluster: its own ServiceAccount, no token mounted, no RBAC.
apiVersion: v1
kind: ServiceAccount
metadata:
  name: graspd
  labels:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
automountServiceAccountToken: false
