# The hands directory graspd loads at start-up (--hands-dir /etc/graspd/hands), as the ConfigMap
# graspd-hands. ConfigMap keys are flat file names, so a manifest's urdf_file must be the bare name
# of another file listed here. graspd reads only *.hand.json (this file is not in the ConfigMap).
# The generated name carries a hash of the contents, so changing a hand rolls the Deployment:
# graspd reads the directory only at start-up, and a broken manifest stops start-up, so a bad
# change leaves new pods failing their startup probe while the old ones keep serving
# (maxUnavailable 0). tri3 is a demo hand written for this project (tri3.urdf); add real hands in
# an overlay with a `behavior: merge` generator of the same name and more `files:`.
# The same directory works locally: graspd --hands-dir deploy/k8s/hands.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization

configMapGenerator:
  - name: graspd-hands
    files:
      - tri3.hand.json
      - tri3.urdf
