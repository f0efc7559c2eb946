# FleetSight locked down (README, "Secure deployment"): TLS on every link, a user and password per
# service, and the router's access control. Paths are relative to deploy/, so run from there:
#   deploy/certs/make-test-ca.sh deploy/certs/test      # TEST ONLY credentials (never committed)
#   cd deploy && fleetsight up --config fleetsight-secure.yaml
# Everything else is the default system (deploy/fleetsight.yaml). `{service}` in the user and
# file names becomes each service's name, so every process has its own identity.

zenoh:                      # each service: a TLS client of the router, known by its user name
  mode: client
  connect: ["tls/127.0.0.1:7447"]
  tls:
    root_ca_certificate: certs/test/ca.pem
  auth:
    user: "{service}"
    password_file: "certs/test/{service}.password"

router:
  listen: ["tls/0.0.0.0:7447"]   # beyond loopback: the robots' network reaches it
  tls:
    certificate: certs/test/router.pem
    private_key: certs/test/router.key
  auth:
    dictionary_file: certs/test/users.txt   # user:password lines; nobody else gets in
  access_control:
    enabled: true
    default_permission: deny
    rules:
      # Every service announces itself and its status, and reads the others'.
      - id: housekeeping
        messages: [put, declare_subscriber, liveliness_token, declare_liveliness_subscriber,
                   liveliness_query, query, reply, declare_queryable]
        permission: allow
        key_exprs: ["fleetsight/@alive/**", "fleetsight/@status/**", "fleetsight/@clock/**"]
      # Publishing is a put coming in (ingress). Subscribing is two rules: the declaration
      # comes in, the samples go out (egress); one rule for both flows would let a reader publish.
      - {id: publish-frames, messages: [put], flows: [ingress], permission: allow,
         key_exprs: ["fleetsight/*/frame", "fleetsight/*/groundtruth"]}
      - {id: publish-detections, messages: [put], flows: [ingress], permission: allow,
         key_exprs: ["fleetsight/*/detections"]}
      - {id: publish-poses, messages: [put], flows: [ingress], permission: allow,
         key_exprs: ["fleetsight/*/poses"]}
      - {id: publish-tracks, messages: [put], flows: [ingress], permission: allow,
         key_exprs: ["fleetsight/*/tracks"]}
      # A publisher sends only where a subscriber was declared: it must learn of them (egress).
      - {id: learn-subscribers, messages: [declare_subscriber], flows: [egress], permission: allow,
         key_exprs: ["fleetsight/*/*"]}
      - {id: subscribe-frames, messages: [declare_subscriber], flows: [ingress],
         permission: allow, key_exprs: ["fleetsight/*/frame"]}
      - {id: receive-frames, messages: [put], flows: [egress], permission: allow,
         key_exprs: ["fleetsight/*/frame"]}
      - {id: subscribe-detections, messages: [declare_subscriber], flows: [ingress],
         permission: allow, key_exprs: ["fleetsight/*/detections"]}
      - {id: receive-detections, messages: [put], flows: [egress], permission: allow,
         key_exprs: ["fleetsight/*/detections"]}
      - {id: subscribe-poses-tracks, messages: [declare_subscriber], flows: [ingress],
         permission: allow, key_exprs: ["fleetsight/*/poses", "fleetsight/*/tracks"]}
      - {id: receive-poses-tracks, messages: [put], flows: [egress], permission: allow,
         key_exprs: ["fleetsight/*/poses", "fleetsight/*/tracks"]}
    subjects:
      - {id: camera, usernames: [camera]}
      - {id: detector, usernames: [detector]}
      - {id: pose, usernames: [pose]}
      - {id: tracker, usernames: [tracker]}
      - {id: gateway, usernames: [gateway]}
      - {id: robot, usernames: [robot]}   # a client on the robots' network
    policies:
      - {id: camera, subjects: [camera], rules: [housekeeping, learn-subscribers, publish-frames]}
      - {id: detector, subjects: [detector],
         rules: [housekeeping, learn-subscribers, subscribe-frames, receive-frames,
                 publish-detections]}
      - {id: pose, subjects: [pose],
         rules: [housekeeping, learn-subscribers, subscribe-detections, receive-detections,
                 publish-poses]}
      - {id: tracker, subjects: [tracker],
         rules: [housekeeping, learn-subscribers, subscribe-detections, receive-detections,
                 subscribe-poses-tracks,
                 receive-poses-tracks, publish-tracks]}
      - {id: gateway, subjects: [gateway],
         rules: [housekeeping, subscribe-poses-tracks, receive-poses-tracks]}
      - {id: robot, subjects: [robot], rules: [subscribe-poses-tracks, receive-poses-tracks]}
