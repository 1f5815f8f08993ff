#!/usr/bin/env bash
# Makes a test certificate authority and one TLS certificate per operating
# room role (robot, controller, console, intruder), each with the role as
# its common name (what Zenoh's access control matches), valid for
# localhost and 127.0.0.1; then writes a Zenoh configuration per role into
# DIR from workspaces/zenoh/*.json5 with the paths filled in.
#
#   scripts/make-test-certs.sh DIR [WORKSPACE]
#
# For tests and lab trials only: real deployments use their own PKI.
set -euo pipefail
dir=${1:?usage: make-test-certs.sh DIR [WORKSPACE]}
ws=${2:-lwa3-camera-3nodes}
here=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
cd "$dir"
openssl req -x509 -newkey rsa:2048 -nodes -days 30 -subj "/CN=trocar test CA" \
    -keyout ca.key -out ca.pem 2>/dev/null
for role in robot controller console intruder; do
    openssl req -newkey rsa:2048 -nodes -subj "/CN=$role" \
        -keyout "$role.key" -out "$role.csr" 2>/dev/null
    printf 'subjectAltName=DNS:localhost,IP:127.0.0.1\nextendedKeyUsage=serverAuth,clientAuth\n' > "$role.ext"
    openssl x509 -req -in "$role.csr" -CA ca.pem -CAkey ca.key -CAcreateserial \
        -days 30 -extfile "$role.ext" -out "$role.pem" 2>/dev/null
    rm -f "$role.csr" "$role.ext"
done
fill() {
    sed -e "s|@DIR@|$dir|g" -e "s|@WS@|$ws|g" -e "s|@ROLE@|$2|g" "$here/workspaces/zenoh/$1" > "$dir/$2.json5"
}
fill robot-acl.json5 robot
for role in controller console intruder; do
    fill peer-tls.json5 "$role"
done
echo "certificates and zenoh configurations in $dir"
