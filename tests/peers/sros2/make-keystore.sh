#!/usr/bin/env bash
# Build an SROS2-layout keystore with the openssl CLI only, mirroring what
# `ros2 security create_keystore` + `ros2 security create_enclave` write
# (sros2 rolling/jazzy: sros2/keystore/_keystore.py, _enclave.py,
# _permission.py, _utilities.py, policy/defaults/dds/governance.xml,
# policy/defaults/policy.xml through policy/templates/dds/permissions.xsl).
#
#   make-keystore.sh KEYSTORE [ENCLAVE...]      (default enclaves: /flexcrank /peer)
#
# Env: ROS_DOMAIN_ID (default 0) goes into governance and permissions;
#      CA_CN (default sros2CA) is the common name of the one self-signed CA
#      that, as in sros2, is both the identity CA and the permissions CA.
#      DISCOVERY_PROTECTION, LIVELINESS_PROTECTION (default ENCRYPT), RTPS_PROTECTION
#      (default SIGN), METADATA_PROTECTION, DATA_PROTECTION (default ENCRYPT) override the
#      sros2 governance defaults (NONE|SIGN|ENCRYPT), e.g. METADATA_PROTECTION=NONE
#      RTPS_PROTECTION=NONE leaves only the serialized payload encrypted (visible in captures).
#      PUBLISH_TOPICS, SUBSCRIBE_TOPICS (space-separated DDS topic names, e.g. "rt/joint_states")
#      replace sros2's default grant (every ROS topic, service and action) for the enclaves
#      made by this call; "" grants none (ros_discovery_info is always granted, as in sros2).
# Re-running on an existing keystore keeps its CA and adds/refreshes enclaves.
set -euo pipefail
[[ $# -ge 1 ]] || { echo "usage: $0 KEYSTORE [ENCLAVE...]" >&2; exit 2; }
KS=$1; shift
ENCLAVES=("$@"); [[ ${#ENCLAVES[@]} -gt 0 ]] || ENCLAVES=(/flexcrank /peer)
DOMAIN=${ROS_DOMAIN_ID:-0}
CA_CN=${CA_CN:-sros2CA}
DAYS=3650
DISC=${DISCOVERY_PROTECTION:-ENCRYPT} LIVE=${LIVELINESS_PROTECTION:-ENCRYPT}
RTPS=${RTPS_PROTECTION:-SIGN} META=${METADATA_PROTECTION:-ENCRYPT} DATA=${DATA_PROTECTION:-ENCRYPT}

mkdir -p "$KS"/{public,private,enclaves}
KS=$(cd "$KS" && pwd)
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT

# openssl ca lets us back-date notBefore by a day, as sros2 does
# (_utilities.build_key_and_cert: utcnow - 1 day .. utcnow + 3650 days).
# VALID_DAYS (default 3650) sets the certificates' life from now; a negative
# value makes them expired that many days ago (for the refusal tests: made
# on a keystore whose CA exists, only the new enclaves' certificates).
DAYS=${VALID_DAYS:-$DAYS}
if (( DAYS < 0 )); then
  start=$(date -u -d "$(( 1 - DAYS )) days ago" +%Y%m%d%H%M%SZ)
  end=$(date -u -d "$(( -DAYS )) days ago" +%Y%m%d%H%M%SZ)
else
  start=$(date -u -d '1 day ago' +%Y%m%d%H%M%SZ)
  end=$(date -u -d "$DAYS days" +%Y%m%d%H%M%SZ)
fi
mkdir -p "$work/db"; : > "$work/db/index.txt"
cat > "$work/ca.cnf" <<EOF
[ ca ]
default_ca = sros2
[ sros2 ]
database        = $work/db/index.txt
new_certs_dir   = $work/db
serial          = $work/db/serial
default_md      = sha256
policy          = any
unique_subject  = no
email_in_dn     = no
copy_extensions = none
[ any ]
commonName = supplied
[ req ]
distinguished_name = dn
prompt = no
[ dn ]
[ v3_ca ]
basicConstraints = critical, CA:TRUE, pathlen:1
[ v3_leaf ]
basicConstraints = CA:FALSE
EOF

keygen() {  # ECDSA P-256 (prime256v1, DDS-Security 9.3.1), PKCS#8 PEM, unencrypted
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null
  chmod 600 "$1"
}
sign_cert() {  # CSR_SUBJECT KEY OUT EXT [CA_CERT CA_KEY]   (no CA => self-signed)
  local subj=$1 key=$2 out=$3 ext=$4
  openssl req -new -config "$work/ca.cnf" -key "$key" -subj "$subj" -out "$work/req.csr"
  openssl rand -hex 16 > "$work/db/serial"
  if [[ $# -ge 6 ]]; then
    openssl ca -batch -notext -config "$work/ca.cnf" -extensions "$ext" \
      -startdate "$start" -enddate "$end" -cert "$5" -keyfile "$6" \
      -in "$work/req.csr" -out "$out" 2>"$work/ca.log" || { cat "$work/ca.log" >&2; exit 1; }
  else
    openssl ca -batch -notext -selfsign -config "$work/ca.cnf" -extensions "$ext" \
      -startdate "$start" -enddate "$end" -keyfile "$key" \
      -in "$work/req.csr" -out "$out" 2>"$work/ca.log" || { cat "$work/ca.log" >&2; exit 1; }
  fi
}
smime_sign() {  # IN OUT : detached S/MIME, text/plain, SHA-256 (sros2 _sign_bytes)
  openssl smime -sign -text -md sha256 -in "$1" -out "$2" \
    -signer "$KS/public/permissions_ca.cert.pem" -inkey "$KS/private/permissions_ca.key.pem"
}
iso() { date -u -d "$(openssl x509 -noout "-$1" -in "$2" | cut -d= -f2)" +%Y-%m-%dT%H:%M:%S; }

# ---- keystore: CA (ca.* with identity_ca.* / permissions_ca.* symlinks) ----
if [[ ! -f $KS/private/ca.key.pem ]]; then
  keygen "$KS/private/ca.key.pem"
  sign_cert "/CN=$CA_CN" "$KS/private/ca.key.pem" "$KS/public/ca.cert.pem" v3_ca
  for n in identity_ca permissions_ca; do
    ln -sfn ca.cert.pem "$KS/public/$n.cert.pem"
    ln -sfn ca.key.pem "$KS/private/$n.key.pem"
  done
fi

# ---- governance (sros2 policy/defaults/dds/governance.xml, domain id substituted) ----
if [[ ! -f $KS/enclaves/governance.p7s ]]; then
  cat > "$KS/enclaves/governance.xml" <<EOF
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id>$DOMAIN</id>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>$DISC</discovery_protection_kind>
      <liveliness_protection_kind>$LIVE</liveliness_protection_kind>
      <rtps_protection_kind>$RTPS</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>$META</metadata_protection_kind>
          <data_protection_kind>$DATA</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
  smime_sign "$KS/enclaves/governance.xml" "$KS/enclaves/governance.p7s"
fi

# ---- enclaves ----
topics() {  # what permissions.xsl emits for sros2's default policy.xml (all of /*), sorted
  local t
  for t in 'rq/*/_action/cancel_goalRequest' 'rq/*/_action/get_resultRequest' \
           'rq/*/_action/send_goalRequest' 'rq/*Request' 'rr/*/_action/cancel_goalReply' \
           'rr/*/_action/get_resultReply' 'rr/*/_action/send_goalReply' \
           'rt/*/_action/feedback' 'rt/*/_action/status' 'rr/*Reply' 'rt/*'; do
    echo "            <topic>$t</topic>"
  done
}
grants() {  # KIND: the <topic> lines of the publish or subscribe grant
  local var="${1}_TOPICS" t
  if [[ -z ${!var+set} ]]; then topics; return; fi
  for t in ${!var}; do echo "            <topic>$t</topic>"; done
}
for enclave in "${ENCLAVES[@]}"; do
  [[ $enclave == /* ]] || { echo "enclave must be absolute: $enclave" >&2; exit 2; }
  rel=${enclave#/}; dir=$KS/enclaves/$rel
  mkdir -p "$dir"
  for c in identity_ca.cert.pem permissions_ca.cert.pem; do
    ln -sfn "$(realpath -s --relative-to="$dir" "$KS/public/$c")" "$dir/$c"
  done
  ln -sfn "$(realpath -s --relative-to="$dir" "$KS/enclaves/governance.p7s")" "$dir/governance.p7s"
  if [[ ! -f $dir/cert.pem || ! -f $dir/key.pem ]]; then
    keygen "$dir/key.pem"
    sign_cert "/CN=${enclave//\//\\/}" "$dir/key.pem" "$dir/cert.pem" v3_leaf \
      "$KS/public/identity_ca.cert.pem" "$KS/private/identity_ca.key.pem"
  fi
  nb=$(iso startdate "$dir/cert.pem"); na=$(iso enddate "$dir/cert.pem")
  cat > "$dir/permissions.xml" <<EOF
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="$enclave">
      <subject_name>CN=$enclave</subject_name>
      <validity>
        <not_before>$nb</not_before>
        <not_after>$na</not_after>
      </validity>
      <allow_rule>
        <domains>
          <id>$DOMAIN</id>
        </domains>
        <publish>
          <topics>
$(grants PUBLISH)
          </topics>
        </publish>
        <subscribe>
          <topics>
$(grants SUBSCRIBE)
          </topics>
        </subscribe>
      </allow_rule>
      <allow_rule>
        <domains>
          <id>$DOMAIN</id>
        </domains>
        <publish>
          <topics>
            <topic>ros_discovery_info</topic>
          </topics>
        </publish>
        <subscribe>
          <topics>
            <topic>ros_discovery_info</topic>
          </topics>
        </subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
  smime_sign "$dir/permissions.xml" "$dir/permissions.p7s"
done
echo "$KS"
