# FleetSight kustomize base (README, 'Deploy'): router
apiVersion: apps/v1
kind: Deployment
metadata:
  name: fleetsight-router
  labels:
    app.kubernetes.io/name: fleetsight
    app.kubernetes.io/component: router
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: fleetsight
      app.kubernetes.io/component: router
  template:
    metadata:
      labels:
        app.kubernetes.io/name: fleetsight
        app.kubernetes.io/component: router
    spec:
      containers:
      - name: router
        image: eclipse/zenoh:1.10.2
        args:
        - --config
        - /etc/zenoh/router.json5
        ports:
        - name: zenoh
          containerPort: 7447
        volumeMounts:
        - name: router-config
          mountPath: /etc/zenoh/router.json5
          subPath: zenoh-router.json5
          readOnly: true
        readinessProbe:
          tcpSocket:
            port: zenoh
          periodSeconds: 10
        livenessProbe:
          tcpSocket:
            port: zenoh
          periodSeconds: 20
        securityContext:
          allowPrivilegeEscalation: false
          capabilities:
            drop:
            - ALL
      volumes:
      - name: router-config
        configMap:
          name: fleetsight-router-config
---
apiVersion: v1
kind: Service
metadata:
  name: fleetsight-router
  labels:
    app.kubernetes.io/name: fleetsight
    app.kubernetes.io/component: router
spec:
  selector:
    app.kubernetes.io/name: fleetsight
    app.kubernetes.io/component: router
  ports:
  - name: zenoh
    port: 7447
    targetPort: zenoh
