#!/usr/bin/env bash
# Make the secrets the secure router config (router-secure.json5) needs:
#
#   services/zenoh/make-secrets.sh [DIR] [HOST...]    # default DIR: build/zenoh-secrets
#
# DIR/ca.pem, DIR/ca-key.pem      a private CA (10 years)
# DIR/router.pem, router-key.pem  the router's TLS certificate, valid for localhost,
#                                 127.0.0.1, "router" and every HOST given (names or IPs)
# DIR/users.txt                   the router's user:password dictionary, a random password
#                                 per principal: gate, learner, sim, op-0, op-1
# DIR/client-<user>.json5         a client config per principal (CA + user/password)
# Existing files are kept (rerun to add a HOST: delete router*.pem first). DIR is
# mounted read-only at /app/secrets by services/compose.secure.yaml. Keep it out of git.
set -euo pipefail
cd "$(dirname "$0")/../.."

dir="${1:-build/zenoh-secrets}"
shift || true
users=(gate learner sim op-0 op-1)
mkdir -p "$dir"
chmod 700 "$dir"

if [ ! -f "$dir/ca.pem" ]; then
  openssl req -x509 -newkey rsa:2048 -nodes -days 3650 -subj "/CN=hiril-zenoh-ca" \
    -keyout "$dir/ca-key.pem" -out "$dir/ca.pem" 2>/dev/null
fi
if [ ! -f "$dir/router.pem" ]; then
  san="DNS:localhost,IP:127.0.0.1,DNS:router"
  for h in "$@"; do
    if [[ "$h" =~ ^[0-9.]+$ || "$h" == *:* ]]; then san="$san,IP:$h"; else san="$san,DNS:$h"; fi
  done
  openssl req -newkey rsa:2048 -nodes -subj "/CN=router" -keyout "$dir/router-key.pem" \
    -out "$dir/router.csr" 2>/dev/null
  openssl x509 -req -in "$dir/router.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca-key.pem" -CAcreateserial \
    -days 825 -out "$dir/router.pem" -extfile <(printf "subjectAltName=%s\nextendedKeyUsage=serverAuth\n" "$san") \
    2>/dev/null
  rm -f "$dir/router.csr" "$dir/ca.srl"
fi
touch "$dir/users.txt"
for u in "${users[@]}"; do
  if ! grep -q "^$u:" "$dir/users.txt"; then
    echo "$u:$(openssl rand -hex 16)" >>"$dir/users.txt"
  fi
  pw="$(grep "^$u:" "$dir/users.txt" | head -n 1 | cut -d: -f2-)"
  cat >"$dir/client-$u.json5" <<JSON
// Client side of services/zenoh/router-secure.json5 for principal "$u" (generated).
{
  transport: {
    link: { tls: { root_ca_certificate: "/app/secrets/ca.pem" } },
    auth: { usrpwd: { user: "$u", password: "$pw" } },
  },
}
JSON
done
chmod 600 "$dir"/*
# The image's services run as uid 10001 (user hiril): give it the files.
if [ "$(id -u)" -eq 0 ]; then
  chown -R "${HIRIL_SECRETS_UID:-10001}:${HIRIL_SECRETS_UID:-10001}" "$dir"
else
  echo "note: the containers run as uid 10001; make $dir readable for it: sudo chown -R 10001 $dir" >&2
fi
echo "zenoh secrets in $dir: CA, router certificate, users ${users[*]}"
