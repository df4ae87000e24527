#!/usr/bin/env bash
# One trial of the one-sided lease-end reproduction (README.md beside it; docs/RELIABILITY.md,
# "A secured pair after a lease ended on one side"). Root; needs ip, tc, openssl, g++ and
# libfastrtps-dev. Builds repro.cpp and makes the identities (deploy/security/make-security.sh)
# into $WORK (default /tmp/ttvla-secure-lease) on first use.
#   run.sh MODE CUT [OUTAGE_S] [LEASE_S] [-- extra repro args for BOTH processes]
#   MODE: secure | plain
#   CUT:  writer  (every packet the writer's namespace sends is dropped: the READER stops hearing
#                  the writer and its lease for the writer ends; the writer keeps hearing the reader)
#         reader  (the reader's egress: the WRITER's lease for the reader ends)
#         both    (both: a symmetric outage)
#         none    (no outage: a check of the set-up)
# Prints one line: RESULT mode=.. cut=.. outage=.. lease=.. recovered=yes|no t_recover_ms=..
#   dropped_by_writer=N dropped_by_reader=N, and keeps the logs in $WORK/logs/<tag>/.
# Env: ID_W (writer identity, default sim), ID_R (reader identity, default inference),
#      WAIT_S (how long to wait for data after the outage, default 60), TAG, WORK.
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../../.." && pwd)
work=${WORK:-/tmp/ttvla-secure-lease}
mkdir -p "$work"
[[ -x "$work/repro" && "$work/repro" -nt "$here/repro.cpp" ]] ||
  g++ -std=c++17 -O1 "$here/repro.cpp" -lfastrtps -lfastcdr -o "$work/repro" || exit 1
[[ -f "$work/sec/ca.pem" ]] || "$root/deploy/security/make-security.sh" "$work/sec" >/dev/null || exit 1
mode=${1:?mode}; cut=${2:?cut}; outage=${3:-5}; lease=${4:-3}
shift $(( $# >= 4 ? 4 : $# ))
[[ "${1:-}" == "--" ]] && shift
extra=("$@")
id_w=${ID_W:-sim}; id_r=${ID_R:-inference}
wait_s=${WAIT_S:-60}
tag=${TAG:-$mode-$cut-$(date +%H%M%S)-$$}
logs=$work/logs/$tag
mkdir -p "$logs"
nsw=lr_w$$ nsr=lr_r$$ ifw=lrw$$ ifr=lrr$$
aw=10.77.0.1 ar=10.77.0.2
pw= pr=

cleanup() {
  [[ -n "$pw" ]] && kill "$pw" 2>/dev/null
  [[ -n "$pr" ]] && kill "$pr" 2>/dev/null
  sleep 0.5
  [[ -n "$pw" ]] && kill -9 "$pw" 2>/dev/null
  [[ -n "$pr" ]] && kill -9 "$pr" 2>/dev/null
  ip netns del "$nsw" 2>/dev/null
  ip netns del "$nsr" 2>/dev/null
}
trap cleanup EXIT

ip netns add "$nsw" && ip netns add "$nsr" || exit 1
ip link add "$ifw" type veth peer name "$ifr" || exit 1
ip link set "$ifw" netns "$nsw"; ip link set "$ifr" netns "$nsr"
ip -n "$nsw" addr add $aw/24 dev "$ifw"; ip -n "$nsr" addr add $ar/24 dev "$ifr"
for n in "$nsw" "$nsr"; do ip -n "$n" link set lo up; done
ip -n "$nsw" link set "$ifw" up; ip -n "$nsr" link set "$ifr" up
# Permanent neighbour entries: the outage must not also starve ARP (a lost ARP reply would make
# the "working" direction fail too after the neighbour entry goes stale).
mw=$(ip -n "$nsw" -br link show "$ifw" | awk '{print $3}'); mr=$(ip -n "$nsr" -br link show "$ifr" | awk '{print $3}')
ip -n "$nsw" neigh replace $ar lladdr "$mr" dev "$ifw" nud permanent
ip -n "$nsr" neigh replace $aw lladdr "$mw" dev "$ifr" nud permanent
# Egress loss of 100% on one veth: netem where the kernel has it, else a tbf whose 1-byte
# bucket drops every packet (this machine's kernel has no sch_netem). Both drop silently:
# sendto() succeeds, nothing leaves.
lose() {  # lose NS IF
  ip netns exec "$1" tc qdisc add dev "$2" root netem loss 100% 2>/dev/null ||
    ip netns exec "$1" tc qdisc add dev "$2" root tbf rate 1kbit burst 1 latency 1ms
}

sec_w=() sec_r=()
if [[ "$mode" == secure ]]; then
  sec_w=(--sec "$work/sec" --id "$id_w"); sec_r=(--sec "$work/sec" --id "$id_r")
fi
ip netns exec "$nsw" "$work/repro" --role writer --peer $ar --lease "$lease" "${sec_w[@]}" "${extra[@]}" \
  >"$logs/writer.log" 2>&1 &
pw=$!
ip netns exec "$nsr" "$work/repro" --role reader --peer $aw --lease "$lease" "${sec_r[@]}" "${extra[@]}" \
  >"$logs/reader.log" 2>&1 &
pr=$!

now_ms() { date +%s%3N; }
# data after time T (ms) in the reader's log?
data_after() { awk -v t="$1" '$3 == "DATA" && $1 > t { print $1; exit }' "$logs/reader.log"; }

t0=$(now_ms)
first=""
for _ in $(seq 1 300); do
  first=$(data_after 0); [[ -n "$first" ]] && break; sleep 0.1
done
if [[ -z "$first" ]]; then
  echo "RESULT mode=$mode cut=$cut outage=$outage lease=$lease recovered=setup-failed (no data in 30 s) logs=$logs"
  exit 1
fi
echo "setup: first data after $((first - t0)) ms" >"$logs/driver.log"
sleep 3  # let it run a little

t_cut=$(now_ms)
case "$cut" in
  writer) lose "$nsw" "$ifw" ;;
  reader) lose "$nsr" "$ifr" ;;
  both)   lose "$nsw" "$ifw"; lose "$nsr" "$ifr" ;;
  none)   ;;
  *) echo "bad cut $cut"; exit 2 ;;
esac
[[ "$cut" != none ]] && sleep "$outage"
ip netns exec "$nsw" tc qdisc del dev "$ifw" root 2>/dev/null
ip netns exec "$nsr" tc qdisc del dev "$ifr" root 2>/dev/null
t_restore=$(now_ms)
echo "cut=$cut at $t_cut restored at $t_restore" >>"$logs/driver.log"

rec=""
for _ in $(seq 1 $((wait_s * 10))); do
  rec=$(data_after "$t_restore"); [[ -n "$rec" ]] && break; sleep 0.1
done
dw=$(grep -c " PART DROPPED " "$logs/writer.log"); dr=$(grep -c " PART DROPPED " "$logs/reader.log")
rw=$(grep -c " RECREATE " "$logs/writer.log"); rr=$(grep -c " RECREATE " "$logs/reader.log")
if [[ -n "$rec" ]]; then r="recovered=yes t_recover_ms=$((rec - t_restore))"; else r="recovered=no t_recover_ms=-"; fi
echo "RESULT mode=$mode cut=$cut outage=$outage lease=$lease ids=$id_w/$id_r extra='${extra[*]}' $r" \
  "dropped_by_writer=$dw dropped_by_reader=$dr recreated_w=$rw recreated_r=$rr logs=$logs" | tee -a "$logs/driver.log"
