#!/usr/bin/env bash
# On the development machine, before a GPU call: records the commit the call's tree is
# (.devcmd/COMMIT, read there by scripts/device_common.sh) and refuses a tree whose tracked
# files outside results/ differ from it (the result files would name a commit that did not
# run). Also unpack the previous call's results first (tar xzf .../results.tar.gz): a call
# carries the tree as it is here, and a --resume there only sees what is in it.
#   bash scripts/device_prep.sh
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
if [ -n "$(git status --porcelain --untracked-files=no -- . ':(exclude)results')" ]; then
  echo "device_prep.sh: uncommitted changes outside results/; commit them first:" >&2
  git status --short --untracked-files=no -- . ':(exclude)results' >&2
  exit 1
fi
mkdir -p .devcmd
git rev-parse HEAD > .devcmd/COMMIT
echo "device_prep.sh: .devcmd/COMMIT = $(cat .devcmd/COMMIT)"
