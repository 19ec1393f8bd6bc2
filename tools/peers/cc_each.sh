#!/usr/bin/env bash
# cc_each.sh OUTDIR COMPILER [FLAGS...] -- SOURCES...
# Compiles each source to OUTDIR/<basename>.o (mk/peers.mk: generated and fetched code,
# one object folder per binary, so that sources with different flags never mix).
set -euo pipefail
out=$1; shift
cc=()
while [ "$1" != "--" ]; do cc+=("$1"); shift; done
shift
mkdir -p "$out"
for s in "$@"; do
  n=$(basename "$s")
  "${cc[@]}" -c "$s" -o "$out/${n%.*}.o"
done
