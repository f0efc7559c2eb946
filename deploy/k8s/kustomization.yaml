# The base: `kubectl apply -k deploy/k8s` (an overlay sets namespace, images and the real
# cameras). fleetsight.yaml and zenoh-router.json5 here are copies of deploy/'s (kustomize reads
# no file outside its folder); tests/unit/system/test_deploy.py keeps them identical.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
- pairs:
    app.kubernetes.io/part-of: fleetsight
resources:
- router.yaml
- camera.yaml
- detector.yaml
- pose.yaml
- tracker.yaml
- gateway.yaml
configMapGenerator:
- name: fleetsight-config
  files:
  - fleetsight.yaml
- name: fleetsight-router-config
  files:
  - zenoh-router.json5
