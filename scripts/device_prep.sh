#!/usr/bin/env bash
# On the development machine, before a GPU call: records the commit the call's tree is
# (.devcmd/COMMIT, read there by scripts/device_common.sh) and refuses a tree whose tracked
# files outside results/ differ from it (the result files would name a commit that did not
# run): the commit and the "+dirty" are `relay_mjx.provenance.git_commit`'s, the ones every
# result file records. Also unpack the previous call's results first (tar xzf
# .../results.tar.gz): a call carries the tree as it is here, and a --resume there only sees
# what is in it.
#   bash scripts/device_prep.sh
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
commit=$(env -u RELAY_MJX_COMMIT JAX_PLATFORMS=cpu python -c \
  "from relay_mjx import provenance; print(provenance.git_commit())")
if [[ $commit == *+dirty ]]; then
  echo "device_prep.sh: uncommitted changes outside results/; commit them first:" >&2
  git status --short --untracked-files=no -- . ':(exclude)results' >&2
  exit 1
fi
mkdir -p .devcmd
echo "$commit" > .devcmd/COMMIT
echo "device_prep.sh: .devcmd/COMMIT = $commit"
