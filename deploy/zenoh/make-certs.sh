#!/usr/bin/env bash
# A certificate authority and one certificate per host for the bridge's mutual TLS:
#   make-certs.sh DIR HOST[=NAME_OR_IP,...] ...
# writes DIR/ca.pem, DIR/ca.key and DIR/HOST.pem, DIR/HOST.key for each HOST, with the
# names or addresses after `=` as subjectAltName (those the peers connect to). Keep
# ca.key off the hosts; each host needs ca.pem and its own pair.
set -euo pipefail
dir=$1
shift
mkdir -p "$dir"
cd "$dir"
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$1" 2>/dev/null; }
if [ ! -f ca.pem ]; then
    key ca.key
    openssl req -x509 -new -key ca.key -out ca.pem -days 825 -subj "/CN=ergostream site CA" 2>/dev/null
fi
for spec in "$@"; do
    host=${spec%%=*}
    names=""
    if [ "$spec" != "$host" ]; then
        for n in $(echo "${spec#*=}" | tr ',' ' '); do
            if [[ $n =~ ^[0-9.]+$ || $n == *:* ]]; then names+="IP:$n,"; else names+="DNS:$n,"; fi
        done
    fi
    key "$host.key"
    openssl req -new -key "$host.key" -out "$host.csr" -subj "/CN=$host" 2>/dev/null
    printf 'subjectAltName=%s\nextendedKeyUsage=serverAuth,clientAuth\n' "${names%,}" > "$host.ext"
    [ -n "$names" ] || printf 'extendedKeyUsage=serverAuth,clientAuth\n' > "$host.ext"
    openssl x509 -req -in "$host.csr" -CA ca.pem -CAkey ca.key -CAcreateserial -out "$host.pem" \
        -days 825 -extfile "$host.ext" 2>/dev/null
    rm -f "$host.csr" "$host.ext"
done
