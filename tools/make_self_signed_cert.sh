#!/bin/sh
# A self-signed certificate for the gateway's TLS (gateway.ssl_certfile / ssl_keyfile), valid for
# localhost, 127.0.0.1 and the names given: for a lab network, not for the internet.
#
#   tools/make_self_signed_cert.sh DIR [HOSTNAME_OR_IP ...]
#
# writes DIR/gateway.crt and DIR/gateway.key (RSA 2048, 365 days). Clients trust it by pointing
# at the .crt (curl --cacert DIR/gateway.crt, httpx.get(..., verify="DIR/gateway.crt")).
set -eu
dir=${1:?usage: $0 DIR [HOSTNAME_OR_IP ...]}
shift
names="DNS:localhost,IP:127.0.0.1"
for name in "$@"; do
    case $name in
        *[!0-9.]*) names="$names,DNS:$name" ;;
        *) names="$names,IP:$name" ;;
    esac
done
mkdir -p "$dir"
openssl req -x509 -newkey rsa:2048 -nodes -days 365 -subj "/CN=fleetsight-gateway" \
    -addext "subjectAltName=$names" -addext "basicConstraints=critical,CA:TRUE" \
    -addext "keyUsage=critical,digitalSignature,keyEncipherment,keyCertSign" \
    -keyout "$dir/gateway.key" -out "$dir/gateway.crt" 2>/dev/null
chmod 600 "$dir/gateway.key"
echo "wrote $dir/gateway.crt and $dir/gateway.key for $names"
