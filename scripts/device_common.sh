# Sourced by a GPU call script (bash, on the device machine, from the repo root):
#   LOGDIR=results/logs/gpu_sNN source scripts/device_common.sh
#   step NAME LIMIT_S CMD...   # one measurement: its log in LOGDIR/NAME.log, its tail printed,
#                              # and every results/ file written since the call began packed
#                              # into $OUT/results.tar.gz after each step (a later cut loses only
#                              # the step it cut)
# The commit the result files name comes from .devcmd/COMMIT, written on the development
# machine by scripts/device_prep.sh (the copied tree has no usable .git); RELAY_MJX_COMMIT, if
# set, wins. Either must be a full 40-character sha.
export RELAY_MJX_COMMIT=${RELAY_MJX_COMMIT:-$(cat .devcmd/COMMIT 2>/dev/null)} PYTHONUNBUFFERED=1
if [[ ! $RELAY_MJX_COMMIT =~ ^[0-9a-f]{40}$ ]]; then
  echo "device_common.sh: no commit (run scripts/device_prep.sh before the call, or set" \
       "RELAY_MJX_COMMIT to a full sha); got '${RELAY_MJX_COMMIT}'" >&2
  exit 2
fi
# (kept under another name: an assignment before `source` lasts only while it runs)
call_logdir=${LOGDIR:?set LOGDIR to the folder of this session, e.g. results/logs/gpu_s34}
mkdir -p "$call_logdir"
stamp=/tmp/stamp_$$; touch "$stamp"; sleep 1
pack() { find results -newer "$stamp" -type f | tar czf "$OUT/results.tar.gz" -T -; }
step() {
  local name=$1 lim=$2; shift 2
  echo "=== $name ($(date +%T)) $*"
  local s=$(date +%s)
  timeout -s INT "$lim" "$@" > "$call_logdir/$name.log" 2>&1
  echo "=== $name rc=$? after $(( $(date +%s) - s )) s"
  grep -v -e '^Module ' -e 'Failed to import' "$call_logdir/$name.log" | tail -n 8
  pack
}
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
