#!/bin/sh
# TEST ONLY: a throw-away certificate authority and certificates for trying FleetSight's TLS and
# mutual TLS (README, "Secure deployment"). The keys are unencrypted and the CA signs anything
# this script is told to; a lab's real certificates come from its own PKI. Nothing this writes
# is committed (deploy/certs/.gitignore).
#
#   deploy/certs/make-test-ca.sh OUT_DIR [NAME ...]
#
# writes OUT_DIR/ca.pem (give it to every side as root_ca_certificate), and for the router and
# each NAME (default: the services and a robot client) NAME.pem + NAME.key, common name NAME,
# valid for the host names NAME, router and localhost and for 127.0.0.1 (the router certificate
# must name the host clients dial; add yours to HOSTS, e.g. HOSTS="DNS:gpu-box,IP:10.0.0.5").
set -eu
out=${1:?usage: make-test-ca.sh OUT_DIR [NAME ...]}
shift
[ "$#" -gt 0 ] || set -- camera detector pose tracker gateway robot
days=${DAYS:-30}
mkdir -p "$out"
umask 077
openssl req -x509 -newkey rsa:2048 -nodes -days "$days" -subj "/CN=FleetSight test CA" \
    -keyout "$out/ca.key" -out "$out/ca.pem" 2>/dev/null
for name in router "$@"; do
    openssl req -newkey rsa:2048 -nodes -subj "/CN=$name" \
        -keyout "$out/$name.key" -out "$out/$name.csr" 2>/dev/null
    printf 'subjectAltName=DNS:%s,DNS:router,DNS:localhost,IP:127.0.0.1%s\n' \
        "$name" "${HOSTS:+,$HOSTS}" >"$out/$name.ext"
    openssl x509 -req -in "$out/$name.csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" \
        -CAcreateserial -days "$days" -extfile "$out/$name.ext" -out "$out/$name.pem" 2>/dev/null
    rm "$out/$name.csr" "$out/$name.ext"
done
chmod 644 "$out"/*.pem
echo "test CA and certificates for: router $* in $out (test only, valid $days days)"
# User/password credentials for the same names (router: the dictionary it checks them against).
: >"$out/users.txt"
for name in "$@"; do
    password=$(openssl rand -hex 16)
    printf '%s\n' "$password" >"$out/$name.password"
    printf '%s:%s\n' "$name" "$password" >>"$out/users.txt"
done
echo "passwords: $out/NAME.password, the router's dictionary: $out/users.txt (test only)"
