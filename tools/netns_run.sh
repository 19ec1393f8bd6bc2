#!/usr/bin/env bash
# Runs CMD inside a private network namespace with only `lo`, up, and a multicast route
# on it (224.0.0.0/4 dev lo), so LCM's udpm:// provider works and no packet can leave the
# machine (SPEC 8, PLATFORM "LCM").  The exit status of CMD is passed through; a failure
# of the runner itself exits 125 with a reason on stderr.
#
# usage: tools/netns_run.sh CMD [ARG...]
# Needs root, or unprivileged user namespaces (then it falls back to `unshare -r -n`).
set -euo pipefail

prog=${0##*/}
if [ $# -eq 0 ] || [ "$1" = -h ] || [ "$1" = --help ]; then
  echo "usage: $prog CMD [ARG...]   (runs CMD in a private network namespace)" >&2
  exit 2
fi

# Pick how to enter a new network namespace: directly as root, else through a user
# namespace that maps us to root (needed for `ip link set lo up`).
unshare_cmd=()
err=$(unshare -n true 2>&1) && unshare_cmd=(unshare -n)
if [ ${#unshare_cmd[@]} -eq 0 ]; then
  err2=$(unshare -r -n true 2>&1) && unshare_cmd=(unshare -r -n)
fi
if [ ${#unshare_cmd[@]} -eq 0 ]; then
  echo "$prog: cannot create a private network namespace:" >&2
  echo "  unshare -n: ${err:-failed}" >&2
  echo "  unshare -r -n: ${err2:-failed}" >&2
  echo "  (needs root, or unprivileged user namespaces: sysctl kernel.unprivileged_userns_clone=1)" >&2
  exit 125
fi

# The inner shell sets up the namespace, then execs CMD so its status is ours.
# shellcheck disable=SC2016
exec "${unshare_cmd[@]}" -- bash -c '
  prog=$0
  if ! ip link set lo up || ! ip route add 224.0.0.0/4 dev lo; then
    echo "$prog: cannot set up lo / the multicast route in the new namespace" >&2
    exit 125
  fi
  exec "$@"
' "$prog" "$@"
