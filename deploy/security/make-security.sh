#!/usr/bin/env bash
# Makes the DDS Security files of a ttvla deployment in DIR (docs/DEPLOY.md, "Security"):
#   ca.pem, ca.key.pem                 one CA (ECDSA P-256) for identities and permissions
#   <identity>.cert.pem, .key.pem      a certificate per service, CN = ttvla-<identity>
#   governance.xml, governance.p7s     join access control, discovery and data encrypted (signed)
#   <identity>.permissions.xml/.p7s    what each identity may publish and subscribe (signed)
# Identities: sim, inference, reward, learner, eval, record (the recorder: subscribes only).
# Only the learner may publish ttvla/lora_delta, only the inference service ttvla/action, only the
# sim ttvla/observation. Keep ca.key.pem off the machines that run the services.
#   make-security.sh DIR [DAYS]
set -euo pipefail
dir=${1:?usage: make-security.sh DIR [DAYS]}
days=${2:-365}
mkdir -p "$dir"
cd "$dir"
subject() { echo "/C=XX/O=ttvla/CN=ttvla-$1"; }
# The subject as DDS compares it: RFC 2253, most specific first.
subject_rfc2253() { echo "CN=ttvla-$1,O=ttvla,C=XX"; }

if [ ! -f ca.pem ]; then
  openssl ecparam -name prime256v1 -genkey -noout -out ca.key.pem
  openssl req -x509 -new -key ca.key.pem -sha256 -days "$days" -subj "/C=XX/O=ttvla/CN=ttvla CA" -out ca.pem
fi

identities=(sim inference reward learner eval record)
for id in "${identities[@]}"; do
  openssl ecparam -name prime256v1 -genkey -noout -out "$id.key.pem"
  openssl req -new -key "$id.key.pem" -subj "$(subject "$id")" -out "$id.csr.pem"
  openssl x509 -req -in "$id.csr.pem" -CA ca.pem -CAkey ca.key.pem -CAcreateserial -sha256 -days "$days" \
    -out "$id.cert.pem" 2>/dev/null
  rm "$id.csr.pem"
done

cat > governance.xml <<'XML'
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>232</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>ENCRYPT</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
XML

# publish / subscribe topics per identity (DDS topic names; partitions are any).
declare -A publishes subscribes
publishes[sim]="ttvla/observation ttvla/sim_state ttvla/episode_status"
subscribes[sim]="ttvla/episode_command ttvla/action"
publishes[inference]="ttvla/action"
subscribes[inference]="ttvla/observation ttvla/episode_command ttvla/lora_delta"
publishes[reward]="ttvla/progress"
subscribes[reward]="ttvla/sim_state ttvla/observation ttvla/episode_command"
publishes[learner]="ttvla/lora_delta"
subscribes[learner]="ttvla/observation ttvla/action ttvla/progress ttvla/episode_command"
publishes[eval]="ttvla/episode_command"
subscribes[eval]="ttvla/episode_status ttvla/progress ttvla/action"
publishes[record]=""
subscribes[record]="ttvla/*"

topics_xml() { for t in $1; do echo "              <topic>$t</topic>"; done; }
not_before=$(date -u +%Y-%m-%dT%H:%M:%S)
not_after=$(date -u -d "+$days days" +%Y-%m-%dT%H:%M:%S)
for id in "${identities[@]}"; do
  {
    echo '<?xml version="1.0" encoding="UTF-8"?>'
    echo '<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">'
    echo '  <permissions>'
    echo "    <grant name=\"ttvla-$id\">"
    echo "      <subject_name>$(subject_rfc2253 "$id")</subject_name>"
    echo "      <validity><not_before>$not_before</not_before><not_after>$not_after</not_after></validity>"
    if [ -n "${publishes[$id]}" ]; then
      echo '      <allow_rule>'
      echo '        <domains><id_range><min>0</min><max>232</max></id_range></domains>'
      echo '        <publish><topics>'
      topics_xml "${publishes[$id]}"
      echo '        </topics><partitions><partition>*</partition></partitions></publish>'
      echo '      </allow_rule>'
    fi
    echo '      <allow_rule>'
    echo '        <domains><id_range><min>0</min><max>232</max></id_range></domains>'
    echo '        <subscribe><topics>'
    topics_xml "${subscribes[$id]}"
    echo '        </topics><partitions><partition>*</partition></partitions></subscribe>'
    echo '      </allow_rule>'
    echo '      <default>DENY</default>'
    echo '    </grant>'
    echo '  </permissions>'
    echo '</dds>'
  } > "$id.permissions.xml"
done

sign() { openssl smime -sign -in "$1" -text -out "$2" -signer ca.pem -inkey ca.key.pem; }
sign governance.xml governance.p7s
for id in "${identities[@]}"; do sign "$id.permissions.xml" "$id.permissions.p7s"; done
echo "make-security: $dir holds the CA, ${#identities[@]} identities (${identities[*]}), signed governance and permissions"
