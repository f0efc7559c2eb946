# FleetSight kustomize base (README, 'Deploy'): gateway
apiVersion: apps/v1
kind: Deployment
metadata:
  name: fleetsight-gateway
  labels:
    app.kubernetes.io/name: fleetsight
    app.kubernetes.io/component: gateway
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: fleetsight
      app.kubernetes.io/component: gateway
  template:
    metadata:
      labels:
        app.kubernetes.io/name: fleetsight
        app.kubernetes.io/component: gateway
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
      - name: gateway
        image: fleetsight-slim:0.1.0
        args:
        - run
        - gateway
        - --instance
        - gateway
        - --config
        - /etc/fleetsight/fleetsight.yaml
        env:
        - name: FLEETSIGHT_ZENOH__MODE
          value: client
        - name: FLEETSIGHT_ZENOH__CONNECT
          value: '["tcp/fleetsight-router:7447"]'
        - name: FLEETSIGHT_GATEWAY__HOST
          value: 0.0.0.0
        # The Service below is ClusterIP (inside the cluster only). Before an Ingress or a
        # LoadBalancer publishes it, set FLEETSIGHT_GATEWAY__READ_TOKENS from a Secret and drop
        # this (README: Gateway, auth).
        - name: FLEETSIGHT_GATEWAY__ALLOW_ANONYMOUS
          value: 'true'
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
          failureThreshold: 2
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
        ports:
        - name: http
          containerPort: 8000
      volumes:
      - name: config
        configMap:
          name: fleetsight-config
      - name: calibration
        configMap:
          name: fleetsight-calibration
          optional: true
---
apiVersion: v1
kind: Service
metadata:
  name: fleetsight-gateway
  labels:
    app.kubernetes.io/name: fleetsight
    app.kubernetes.io/component: gateway
spec:
  selector:
    app.kubernetes.io/name: fleetsight
    app.kubernetes.io/component: gateway
  ports:
  - name: http
    port: 8000
    targetPort: http
