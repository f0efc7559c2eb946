# FleetSight kustomize base (README, 'Deploy'): camera
apiVersion: apps/v1
kind: Deployment
metadata:
  name: fleetsight-camera
  labels:
    app.kubernetes.io/name: fleetsight
    app.kubernetes.io/component: camera
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: fleetsight
      app.kubernetes.io/component: camera
  template:
    metadata:
      labels:
        app.kubernetes.io/name: fleetsight
        app.kubernetes.io/component: camera
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
      - name: camera
        image: fleetsight-perception:0.1.0
        args:
        - run
        - camera
        - --camera
        - cam0
        - --config
        - /etc/fleetsight/fleetsight.yaml
        env:
        - name: FLEETSIGHT_ZENOH__MODE
          value: client
        - name: FLEETSIGHT_ZENOH__CONNECT
          value: '["tcp/fleetsight-router:7447"]'
        volumeMounts:
        - name: config
          mountPath: /etc/fleetsight/fleetsight.yaml
          subPath: fleetsight.yaml
          readOnly: true
        - name: calibration
          mountPath: /etc/fleetsight/calibration
          readOnly: true
        startupProbe:
          exec: &id001
            command:
            - fleetsight
            - healthcheck
            - --timeout-s
            - '5'
          periodSeconds: 15
          timeoutSeconds: 10
          failureThreshold: 8
        livenessProbe: &id002
          exec: *id001
          periodSeconds: 15
          timeoutSeconds: 10
          failureThreshold: 3
        readinessProbe: *id002
        securityContext:
          allowPrivilegeEscalation: false
          capabilities:
            drop:
            - ALL
        resources:
          requests:
            cpu: 250m
            memory: 256Mi
      volumes:
      - name: config
        configMap:
          name: fleetsight-config
      - name: calibration
        configMap:
          name: fleetsight-calibration
          optional: true
