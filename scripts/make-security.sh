#!/usr/bin/env bash
# Creates a DDS-Security test PKI for FadeLink agents with Debian's openssl:
#   OUT/ca/identity_ca.pem (+ _key)      signs every agent's identity certificate (PKI-DH)
#   OUT/ca/permissions_ca.pem (+ _key)   signs the governance and permissions documents
#   OUT/governance.xml / .p7s            domain-wide protection: discovery, liveliness, topics
#   OUT/<agent>/{cert.pem,key.pem,permissions.xml,permissions.p7s}   one directory per agent
# Roles decide the topics in each agent's grant (everything else is denied):
#   vehicle   publish + subscribe the BEV and status topics
#   rsu       publish BEV and status, subscribe status (a roadside unit shares, it does not fuse)
#   observer  subscribe status only (monitoring consoles)
# Test identities (for the security tests; never use them on a road):
#   --expired NAME    valid chain, but the certificate expired in 2020
#   --no-bev NAME     valid vehicle certificate whose grant lacks the BEV topic (status only)
#   --foreign NAME    certificate from another identity CA (OUT/foreign_ca), with a genuine grant
# Idempotent: existing CAs, keys and certificates are kept; documents are re-signed only when
# their XML changed. Keys are unencrypted PEM because Fast DDS reads them without a passphrase.
#
# Usage: scripts/make-security.sh OUT_DIR [--vehicles N] [--rsus N] [--observers N]
#          [--domain-min D] [--domain-max D] [--bev-topic T] [--status-topic T]
#          [--data-protection ENCRYPT|SIGN|NONE] [--metadata-protection ENCRYPT|SIGN|NONE]
#          [--expired NAME]... [--no-bev NAME]... [--foreign NAME]...
set -euo pipefail

die() { echo "make-security: $*" >&2; exit 1; }
[[ $# -ge 1 && "$1" != -* ]] || die "usage: $0 OUT_DIR [options] (see the header of this script)"
out=$1; shift

vehicles=5 rsus=1 observers=1 domain_min=0 domain_max=230
bev_topic="rt/fadelink/sparse_bev" status_topic="rt/fadelink/agent_status"  # transport/participant.h
data_protection=ENCRYPT metadata_protection=SIGN
expired=() no_bev=() foreign=()
while [[ $# -gt 0 ]]; do
  [[ $# -ge 2 ]] || die "option $1 needs a value"
  case "$1" in
    --vehicles) vehicles=$2 ;;
    --rsus) rsus=$2 ;;
    --observers) observers=$2 ;;
    --domain-min) domain_min=$2 ;;
    --domain-max) domain_max=$2 ;;
    --bev-topic) bev_topic=$2 ;;
    --status-topic) status_topic=$2 ;;
    --data-protection) data_protection=$2 ;;
    --metadata-protection) metadata_protection=$2 ;;
    --expired) expired+=("$2") ;;
    --no-bev) no_bev+=("$2") ;;
    --foreign) foreign+=("$2") ;;
    *) die "unknown option $1" ;;
  esac
  shift 2
done
for n in "$vehicles" "$rsus" "$observers" "$domain_min" "$domain_max"; do
  [[ "$n" =~ ^[0-9]+$ ]] || die "counts and domain ids must be non-negative integers, got '$n'"
done
((domain_min <= domain_max && domain_max <= 232)) || die "domain range $domain_min..$domain_max is not within 0..232"
for p in "$data_protection" "$metadata_protection"; do
  [[ "$p" =~ ^(ENCRYPT|SIGN|NONE)$ ]] || die "protection kind must be ENCRYPT, SIGN or NONE, got '$p'"
done
command -v openssl >/dev/null || die "openssl not found (scripts/setup.sh installs it)"

mkdir -p "$out/ca"
out=$(cd "$out" && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# A minimal openssl config so Debian's default openssl.cnf extensions do not leak in.
cat >"$work/openssl.cnf" <<'EOF'
[ req ]
distinguished_name = dn
prompt = no
[ dn ]
[ v3_ca ]
basicConstraints = critical, CA:TRUE
# digitalSignature: the permissions CA also S/MIME-signs documents (PKCS7_verify checks it).
keyUsage = critical, keyCertSign, cRLSign, digitalSignature
subjectKeyIdentifier = hash
[ v3_agent ]
basicConstraints = critical, CA:FALSE
keyUsage = critical, digitalSignature, keyAgreement
subjectKeyIdentifier = hash
authorityKeyIdentifier = keyid
[ ca ]
default_ca = expired_ca
[ expired_ca ]
database = $ENV::FL_CA_DIR/index.txt
new_certs_dir = $ENV::FL_CA_DIR
serial = $ENV::FL_CA_DIR/serial
default_md = sha256
policy = any
unique_subject = no
preserve = yes
copy_extensions = none
x509_extensions = v3_agent
[ any ]
countryName = optional
organizationName = optional
commonName = supplied
EOF
export OPENSSL_CONF="$work/openssl.cnf"
export FL_CA_DIR="$work"  # the config names it; NewAgentCert points it at a database

NewKey() {  # NewKey FILE: an EC P-256 key (PKI-DH supports ECDSA-SHA256), kept if present
  [[ -s "$1" ]] || { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$1" 2>/dev/null; chmod 600 "$1"; }
}

NewCa() {  # NewCa DIR STEM "CN": a self-signed CA valid for 10 years
  local dir=$1 stem=$2 cn=$3
  NewKey "$dir/${stem}_key.pem"
  [[ -s "$dir/$stem.pem" ]] || openssl req -x509 -new -sha256 -days 3650 -key "$dir/${stem}_key.pem" \
      -subj "/C=DE/O=FadeLink/CN=$cn" -extensions v3_ca -out "$dir/$stem.pem"
}

# True when CERT is signed by CA and valid now (an expired test certificate is checked by dates).
CertMatches() { openssl verify -CAfile "$2" "$1" >/dev/null 2>&1; }

NewAgentCert() {  # NewAgentCert NAME CA_DIR CA_STEM [expired]
  local name=$1 ca_dir=$2 ca_stem=$3 mode=${4:-valid} dir="$out/$1"
  mkdir -p "$dir"
  NewKey "$dir/key.pem"
  if [[ -s "$dir/cert.pem" ]]; then
    if [[ $mode == expired ]]; then
      ! openssl x509 -checkend 0 -noout -in "$dir/cert.pem" >/dev/null && return 0
    elif CertMatches "$dir/cert.pem" "$ca_dir/$ca_stem.pem"; then
      return 0
    fi
  fi
  openssl req -new -sha256 -key "$dir/key.pem" -subj "/C=DE/O=FadeLink/CN=$name" -out "$work/$name.csr"
  if [[ $mode == expired ]]; then
    # `openssl x509 -req` cannot back-date; `openssl ca` can, from a throw-away database.
    export FL_CA_DIR="$work/ca-$name"
    mkdir -p "$FL_CA_DIR"; : >"$FL_CA_DIR/index.txt"; openssl rand -hex 8 >"$FL_CA_DIR/serial"
    openssl ca -batch -notext -startdate 20200101000000Z -enddate 20200201000000Z \
        -cert "$ca_dir/$ca_stem.pem" -keyfile "$ca_dir/${ca_stem}_key.pem" \
        -in "$work/$name.csr" -out "$dir/cert.pem" 2>/dev/null
  else
    openssl x509 -req -sha256 -days 3650 -in "$work/$name.csr" -CA "$ca_dir/$ca_stem.pem" \
        -CAkey "$ca_dir/${ca_stem}_key.pem" -set_serial "0x$(openssl rand -hex 8)" \
        -extfile "$OPENSSL_CONF" -extensions v3_agent -out "$dir/cert.pem" 2>/dev/null
  fi
}

SignDoc() {  # SignDoc XML P7S: S/MIME clear-signed by the permissions CA, only if XML changed
  local xml=$1 p7s=$2
  if [[ -s "$p7s" && -s "$p7s.src" ]] && cmp -s "$xml" "$p7s.src"; then return 0; fi
  openssl smime -sign -text -in "$xml" -out "$p7s" \
      -signer "$out/ca/permissions_ca.pem" -inkey "$out/ca/permissions_ca_key.pem"
  cp "$xml" "$p7s.src"
}

WriteIfChanged() {  # WriteIfChanged FILE < content: keeps the file (and its signature) if equal
  cat >"$work/new"
  if [[ -f "$1" ]] && cmp -s "$work/new" "$1"; then return 0; fi
  mv "$work/new" "$1"
}

CopyIfChanged() { cmp -s "$1" "$2" || cp "$1" "$2"; }

Topics() { local t; for t in "$@"; do printf '          <topic>%s</topic>\n' "$t"; done; }

WritePermissions() {  # WritePermissions NAME ROLE [TRUSTED_IDENTITY_CA]
  local name=$1 role=$2 trusted_ca=${3:-$out/ca/identity_ca.pem} dir="$out/$1" subject pub=() sub=()
  subject=$(openssl x509 -noout -subject -nameopt RFC2253 -in "$dir/cert.pem" | sed 's/^subject=//')
  case "$role" in
    vehicle) pub=("$bev_topic" "$status_topic"); sub=("$bev_topic" "$status_topic") ;;
    rsu) pub=("$bev_topic" "$status_topic"); sub=("$status_topic") ;;
    observer) sub=("$status_topic") ;;
    no-bev) pub=("$status_topic"); sub=("$status_topic") ;;
    *) die "unknown role $role" ;;
  esac
  {
    cat <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<!-- FadeLink agent $name, role $role. Generated by scripts/make-security.sh. -->
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <permissions>
    <grant name="$name">
      <subject_name>$subject</subject_name>
      <validity>
        <not_before>2020-01-01T00:00:00</not_before>
        <not_after>2036-01-01T00:00:00</not_after>
      </validity>
      <allow_rule>
        <domains><id_range><min>$domain_min</min><max>$domain_max</max></id_range></domains>
EOF
    if ((${#pub[@]})); then
      printf '        <publish>\n          <topics>\n'; Topics "${pub[@]}"; printf '          </topics>\n        </publish>\n'
    fi
    if ((${#sub[@]})); then
      printf '        <subscribe>\n          <topics>\n'; Topics "${sub[@]}"; printf '          </topics>\n        </subscribe>\n'
    fi
    cat <<EOF
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
  } | WriteIfChanged "$dir/permissions.xml"
  SignDoc "$dir/permissions.xml" "$dir/permissions.p7s"
  # The CAs each agent trusts, next to its own files, so one directory configures an agent.
  CopyIfChanged "$trusted_ca" "$dir/identity_ca.pem"
  CopyIfChanged "$out/ca/permissions_ca.pem" "$dir/permissions_ca.pem"
  CopyIfChanged "$out/governance.p7s" "$dir/governance.p7s"
}

NewCa "$out/ca" identity_ca "FadeLink Identity CA"
NewCa "$out/ca" permissions_ca "FadeLink Permissions CA"

WriteIfChanged "$out/governance.xml" <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<!-- FadeLink domain governance. Generated by scripts/make-security.sh. -->
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>$domain_min</min><max>$domain_max</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>$metadata_protection</metadata_protection_kind>
          <data_protection_kind>$data_protection</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
SignDoc "$out/governance.xml" "$out/governance.p7s"

declare -A roles=()
for ((i = 1; i <= vehicles; ++i)); do roles[vehicle_$i]=vehicle; done
for ((i = 1; i <= rsus; ++i)); do roles[rsu_$i]=rsu; done
for ((i = 1; i <= observers; ++i)); do roles[observer_$i]=observer; done
for name in "${!roles[@]}"; do
  NewAgentCert "$name" "$out/ca" identity_ca
  WritePermissions "$name" "${roles[$name]}"
done
for name in ${expired[@]+"${expired[@]}"}; do
  NewAgentCert "$name" "$out/ca" identity_ca expired
  WritePermissions "$name" vehicle
done
for name in ${no_bev[@]+"${no_bev[@]}"}; do
  NewAgentCert "$name" "$out/ca" identity_ca
  WritePermissions "$name" no-bev
done
if ((${#foreign[@]})); then
  mkdir -p "$out/foreign_ca"
  NewCa "$out/foreign_ca" identity_ca "Foreign Identity CA"
  for name in "${foreign[@]}"; do
    NewAgentCert "$name" "$out/foreign_ca" identity_ca
    # The intruder trusts its own CA, so its participant starts; genuine agents reject it.
    WritePermissions "$name" vehicle "$out/foreign_ca/identity_ca.pem"
  done
fi
echo "make-security: ${#roles[@]} agents in $out (bev topic $bev_topic, status topic $status_topic)"
