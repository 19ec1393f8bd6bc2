#!/usr/bin/env bash
# Runs CMD where a SocketCAN vcan0 exists (SPEC 8, PLATFORM "SocketCAN").
#
# usage: tools/vm/vm_run.sh [--workdir DIR] [--env NAME[=VALUE]]... [--timeout SEC] CMD [ARG...]
#
# 1. If the host kernel can create a vcan link (directly or after `modprobe vcan`), CMD runs
#    in a private network namespace (lo up, multicast route on lo, vcan0 up): the host's
#    network stays untouched.
# 2. Otherwise (the build machines' kernel has no CAN) CMD runs in a small QEMU TCG VM: the
#    Debian kernel package, fetched once with `apt-get download` and cached under build/vm/,
#    a busybox initramfs with the CAN and 9p modules, the host root shared read-only over
#    virtio-9p, the repo (and DIR) shared read-write at the same paths, chroot into the host
#    root.  Inside the VM: stdin is /dev/null, /tmp is an empty tmpfs, the host's root is
#    read-only, and only PATH, HOME, LANG, LC_ALL, TZ, TERM, PYTHON* variables and those
#    named with --env are passed.  Call Python by absolute path (e.g. the repo's
#    .venv/bin/python): there are no pyenv shims in the chroot.
#
# CMD runs in DIR (default: the repo root).  Its exit status is ours.  The runner's own
# failures (no kernel, the VM did not boot, died, or timed out) exit 125 with the reason
# and the tail of the guest console (build/vm/console-last.log) on stderr.
#
# --timeout SEC (default 1800, 0 = none) bounds the whole VM run; the boot alone is bounded
# by VM_RUN_BOOT_TIMEOUT.  Readiness is a file the guest writes once vcan0 is up.
#
# Environment: VM_RUN_FORCE_VM=1 (use the VM even if the host has vcan), VM_RUN_SMP (1:
# with 2 vCPUs, Python runs 2-5x slower under TCG on a loaded 2-core host, measured),
# VM_RUN_MEM (MiB, 2048), VM_RUN_BOOT_TIMEOUT (s, 180), VM_RUN_KERNEL_PKG (a
# linux-image-6.1.0-N-amd64 package name; default: the cached one, else the one
# linux-image-amd64 depends on), VM_RUN_PVH=0 (boot the compressed bzImage instead of the
# extracted ELF), VM_RUN_APPEND (extra kernel arguments), VM_RUN_QUIET=1 (no notes on
# stderr).
set -euo pipefail

prog=vm_run.sh
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
vmdir=$repo/build/vm

die() { echo "$prog: $*" >&2; exit 125; }
note() { [ "${VM_RUN_QUIET:-0}" = 1 ] || echo "$prog: $*" >&2; }
usage() {
  echo "usage: $prog [--workdir DIR] [--env NAME[=VALUE]]... [--timeout SEC] CMD [ARG...]" >&2
  exit 2
}

workdir=$repo
timeout_s=1800
extra_env=()
while [ $# -gt 0 ]; do
  case $1 in
    --workdir) [ $# -ge 2 ] || usage; workdir=$2; shift 2 ;;
    --workdir=*) workdir=${1#*=}; shift ;;
    --env) [ $# -ge 2 ] || usage; extra_env+=("$2"); shift 2 ;;
    --env=*) extra_env+=("${1#*=}"); shift ;;
    --timeout) [ $# -ge 2 ] || usage; timeout_s=$2; shift 2 ;;
    --timeout=*) timeout_s=${1#*=}; shift ;;
    -h|--help) usage ;;
    --) shift; break ;;
    -*) echo "$prog: unknown option $1" >&2; usage ;;
    *) break ;;
  esac
done
[ $# -gt 0 ] || usage
[ -d "$workdir" ] || die "work folder '$workdir' does not exist"
workdir=$(cd "$workdir" && pwd -P)
case $timeout_s in ''|*[!0-9]*) die "--timeout wants whole seconds, got '$timeout_s'" ;; esac

now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }
t_start=$(now)

# ---------------------------------------------------------------- 1. host vcan
# Probe in throw-away namespaces so the host's network is never touched.
unshare_n=()
for u in "unshare -n" "unshare -r -n"; do
  if $u true 2>/dev/null; then read -ra unshare_n <<<"$u"; break; fi
done
host_has_vcan() {
  [ ${#unshare_n[@]} -gt 0 ] || return 1
  "${unshare_n[@]}" ip link add dev vcan0 type vcan 2>/dev/null && return 0
  modprobe -q vcan 2>/dev/null || return 1
  "${unshare_n[@]}" ip link add dev vcan0 type vcan 2>/dev/null
}
if [ "${VM_RUN_FORCE_VM:-0}" != 1 ] && host_has_vcan; then
  note "host kernel has vcan: running in a private network namespace, no VM"
  for e in ${extra_env[@]+"${extra_env[@]}"}; do
    case $e in *=*) export "${e%%=*}=${e#*=}" ;; esac
  done
  # A timeout here is coreutils timeout's: exit status 124.
  tmo=(); [ "$timeout_s" -gt 0 ] && tmo=(timeout --kill-after=10 "$timeout_s")
  # shellcheck disable=SC2016
  exec ${tmo[@]+"${tmo[@]}"} "${unshare_n[@]}" -- bash -c '
    set -e
    ip link set lo up
    ip route add 224.0.0.0/4 dev lo
    ip link add dev vcan0 type vcan
    ip link set vcan0 up
    cd "$1"; shift
    set +e
    exec "$@"
  ' "$prog" "$workdir" "$@"
fi

# ---------------------------------------------------------------- 2. the VM
for t in qemu-system-x86_64 dpkg-deb cpio gzip flock; do
  command -v "$t" >/dev/null || die "'$t' is missing (run tools/setup.sh)"
done
[ -x /bin/busybox ] || die "/bin/busybox missing (install busybox-static)"
if ldd /bin/busybox >/dev/null 2>&1; then die "/bin/busybox is not static (install busybox-static)"; fi
for p in "$repo" "$workdir"; do
  case $p in *[[:space:],]*) die "paths with blanks or commas are not supported: '$p'" ;; esac
done

mkdir -p "$vmdir/runs"
exec 9>"$vmdir/.lock"
flock 9   # one preparer at a time; released after the initramfs exists

# Kernel package: a cached one, else the one the linux-image-amd64 metapackage names.
kpkg_re='^linux-image-6\.1\.0-[0-9]+-amd64$'
deb=
if [ -n "${VM_RUN_KERNEL_PKG:-}" ]; then
  deb=$(ls -1 "$vmdir/${VM_RUN_KERNEL_PKG}"_*_amd64.deb 2>/dev/null | sort -V | tail -n1 || true)
else
  deb=$(ls -1 "$vmdir"/linux-image-6.1.0-*-amd64_*_amd64.deb 2>/dev/null | sort -V | tail -n1 || true)
fi
if [ -z "$deb" ]; then
  find_kpkg() {
    local k
    k=$(apt-cache depends linux-image-amd64 2>/dev/null |
        sed -n 's/^ *Depends: *//p' | grep -E "$kpkg_re" | head -n1 || true)
    [ -n "$k" ] || k=$(apt-cache search --names-only "$kpkg_re" 2>/dev/null |
                       awk '{print $1}' | sort -V | tail -n1 || true)
    echo "$k"
  }
  kpkg=${VM_RUN_KERNEL_PKG:-}
  [ -n "$kpkg" ] || kpkg=$(find_kpkg)
  if [ -z "$kpkg" ] && [ "$(id -u)" = 0 ]; then
    note "no kernel package in apt's lists; running apt-get update"
    apt-get -o DPkg::Lock::Timeout=600 update -q >/dev/null 2>&1 || true
    kpkg=$(find_kpkg)
  fi
  [ -n "$kpkg" ] || die "no linux-image-6.1.0-N-amd64 package known to apt (apt-get update?)"
  note "downloading $kpkg (once; cached in build/vm/)"
  dl=$(mktemp -d "$vmdir/dl.XXXXXX")
  if ! (cd "$dl" && apt-get download -q "$kpkg" >"$dl/log" 2>&1); then
    if [ "$(id -u)" = 0 ]; then
      apt-get -o DPkg::Lock::Timeout=600 update -q >>"$dl/log" 2>&1 || true
    fi
    (cd "$dl" && apt-get download -q "$kpkg" >>"$dl/log" 2>&1) ||
      { cat "$dl/log" >&2; rm -rf "$dl"; die "apt-get download $kpkg failed"; }
  fi
  f=$(ls -1 "$dl"/*.deb) && mv "$f" "$vmdir/" && deb=$vmdir/${f##*/}
  rm -rf "$dl"
fi

# Unpacked tree, cached next to the .deb.
tree=$vmdir/kernel/$(basename "$deb" .deb)
if [ ! -d "$tree" ]; then
  note "unpacking $(basename "$deb")"
  mkdir -p "$vmdir/kernel"
  rm -rf "$tree.tmp"
  dpkg-deb -x "$deb" "$tree.tmp" || die "dpkg-deb -x $deb failed"
  mv "$tree.tmp" "$tree"
fi
kver=$(ls -1 "$tree/lib/modules" | head -n1)
vmlinuz=$tree/boot/vmlinuz-$kver
[ -n "$kver" ] && [ -f "$vmlinuz" ] || die "no kernel image in $tree"
# Boot the uncompressed ELF through PVH (CONFIG_PVH=y in Debian's kernel): it skips the
# BIOS real-mode setup and the xz decompression, which cost about 3.5 s under TCG.
kernel=$vmlinuz
if [ "${VM_RUN_PVH:-1}" = 1 ] && command -v xz >/dev/null; then
  if [ ! -s "$tree/vmlinux" ]; then
    off=$(LC_ALL=C grep -abo $'\xfd7zXZ' "$vmlinuz" | head -n1 | cut -d: -f1 || true)
    if [ -n "$off" ] && grep -q '^CONFIG_PVH=y' "$tree/boot/config-$kver" 2>/dev/null; then
      tail -c +"$((off + 1))" "$vmlinuz" | xz -dc --single-stream >"$tree/vmlinux.tmp" \
        2>/dev/null || true
      if [ "$(head -c4 "$tree/vmlinux.tmp" | od -An -tx1 | tr -d ' ')" = 7f454c46 ]; then
        mv "$tree/vmlinux.tmp" "$tree/vmlinux"
      fi
      rm -f "$tree/vmlinux.tmp"
    fi
  fi
  [ -s "$tree/vmlinux" ] && kernel=$tree/vmlinux
fi

# Initramfs: static busybox, /init, the modules (decompressed) in dependency order.
modules="virtio_ring virtio virtio_pci_modern_dev virtio_pci_legacy_dev virtio_pci
 9pnet 9pnet_virtio netfs fscache 9p can can-raw can-bcm can-dev vcan"
initrd=$vmdir/initramfs-$kver.cpio.gz
if [ ! -f "$initrd" ] || [ "$initrd" -ot "$here/init.sh" ] || [ "$initrd" -ot "$0" ]; then
  note "building $(basename "$initrd")"
  st=$(mktemp -d "$vmdir/initramfs.XXXXXX")
  mkdir -p "$st/bin" "$st/dev" "$st/modules"
  cp /bin/busybox "$st/bin/busybox"
  install -m 755 "$here/init.sh" "$st/init"
  [ "$(id -u)" = 0 ] && mknod "$st/dev/console" c 5 1
  : >"$st/modules/order"
  mdir=$tree/lib/modules/$kver
  for m in $modules; do
    # Module files keep their own spelling (can-raw.ko, virtio_pci.ko), so match exactly.
    src=$(find "$mdir/kernel" -name "$m.ko" -o -name "$m.ko.xz" -o -name "$m.ko.zst" \
            -o -name "$m.ko.gz" | head -n1)
    if [ -z "$src" ]; then
      m_=$(echo "$m" | tr - _)
      if grep -qE "/($m|$m_)\.ko\$" "$mdir/modules.builtin" 2>/dev/null; then continue; fi
      rm -rf "$st"; die "module $m not found in $mdir"
    fi
    case $src in
      *.xz) command -v xz >/dev/null || die "xz is needed for $src (xz-utils)"
            xz -dc "$src" >"$st/modules/$m.ko" ;;
      *.zst) command -v zstd >/dev/null || die "zstd is needed for $src"
             zstd -qdc "$src" >"$st/modules/$m.ko" ;;
      *.gz) gzip -dc "$src" >"$st/modules/$m.ko" ;;
      *) cp "$src" "$st/modules/$m.ko" ;;
    esac
    echo "$m" >>"$st/modules/order"
  done
  (cd "$st" && find . | LC_ALL=C sort | cpio -o -H newc --quiet | gzip -1) >"$initrd.tmp"
  mv "$initrd.tmp" "$initrd"
  rm -rf "$st"
fi
flock -u 9

# One run folder per call, inside the shared repo: command script, output, status.
run=$(mktemp -d "$vmdir/runs/run.XXXXXX")
: >"$run/stdout"; : >"$run/stderr"
{
  echo "# written by vm_run.sh; run by /bin/bash inside the VM's chroot"
  for v in PATH HOME LANG LC_ALL TZ TERM $(compgen -e | grep '^PYTHON' || true); do
    [ -n "${!v+x}" ] && printf 'export %s=%q\n' "$v" "${!v}"
  done
  for e in ${extra_env[@]+"${extra_env[@]}"}; do
    case $e in
      *=*) printf 'export %s=%q\n' "${e%%=*}" "${e#*=}" ;;
      *) [ -n "${!e+x}" ] && printf 'export %s=%q\n' "$e" "${!e}" ;;
    esac
  done
  printf 'cd %q || exit 125\n' "$workdir"
  printf 'exec'; printf ' %q' "$@"; printf '\n'
} >"$run/cmd.sh"

append="console=ttyS0 panic=-1 mitigations=off ${VM_RUN_APPEND:-} vmrun.repo=$repo vmrun.run=$run"
case $workdir/ in "$repo"/*) ;; *) append+=" vmrun.work=$workdir" ;; esac
sm=none; [ "$(id -u)" = 0 ] && sm=passthrough
qemu=(qemu-system-x86_64 -accel tcg,thread=multi -M pc -cpu max
  -smp "${VM_RUN_SMP:-1}" -m "${VM_RUN_MEM:-2048}"
  -nodefaults -no-user-config -display none -no-reboot
  -serial "file:$run/console.log"
  -kernel "$kernel" -initrd "$initrd" -append "$append"
  -fsdev "local,id=fsroot,path=/,readonly=on,security_model=$sm,multidevs=remap"
  -device virtio-9p-pci,fsdev=fsroot,mount_tag=hostroot
  -fsdev "local,id=fsrepo,path=$repo,security_model=$sm,multidevs=remap"
  -device virtio-9p-pci,fsdev=fsrepo,mount_tag=repo)
case $append in *vmrun.work=*)
  qemu+=(-fsdev "local,id=fswork,path=$workdir,security_model=$sm,multidevs=remap"
         -device virtio-9p-pci,fsdev=fswork,mount_tag=work) ;;
esac

qpid=; tpids=()
cleanup() {
  [ -n "$qpid" ] && kill "$qpid" 2>/dev/null && wait "$qpid" 2>/dev/null
  for p in ${tpids[@]+"${tpids[@]}"}; do kill "$p" 2>/dev/null; done
  return 0
}
trap 'cleanup; exit 130' INT
trap 'cleanup; exit 143' TERM
trap cleanup EXIT

t_boot=$(now)
"${qemu[@]}" </dev/null >"$run/qemu.log" 2>&1 &
qpid=$!
# Stream the command's output live (the guest writes it through 9p).
tail -n +1 -f -s 0.2 --pid="$qpid" "$run/stdout" &
tpids+=($!)
tail -n +1 -f -s 0.2 --pid="$qpid" "$run/stderr" >&2 &
tpids+=($!)

boot_timeout=${VM_RUN_BOOT_TIMEOUT:-180}
fail=; boot_s=; done_s=
while kill -0 "$qpid" 2>/dev/null; do
  if [ -z "$boot_s" ] && [ -e "$run/booted" ]; then boot_s=$(elapsed "$t_boot"); fi
  # The status is written just before the power-off, which must not take long.
  if [ -z "$done_s" ] && [ -e "$run/status" ]; then done_s=$(now); fi
  if [ -n "$done_s" ] && awk -v s="$(elapsed "$done_s")" 'BEGIN { exit !(s > 30) }'; then
    note "the VM did not power off 30 s after the command ended; stopping it"
    kill "$qpid" 2>/dev/null || true; break
  fi
  if [ -z "$boot_s" ] && awk -v s="$(elapsed "$t_boot")" -v l="$boot_timeout" \
       'BEGIN { exit !(s > l) }'; then
    fail="the VM did not get ready within ${boot_timeout} s (VM_RUN_BOOT_TIMEOUT)"; break
  fi
  if [ -n "$boot_s" ] && [ "$timeout_s" -gt 0 ] && awk -v s="$(elapsed "$t_boot")" \
       -v l="$timeout_s" 'BEGIN { exit !(s > l) }'; then
    fail="the command did not finish within ${timeout_s} s (--timeout)"; break
  fi
  sleep 0.2
done
if [ -n "$fail" ]; then kill "$qpid" 2>/dev/null || true; fi
qrc=0; wait "$qpid" || qrc=$?
if [ -z "$boot_s" ] && [ -e "$run/booted" ]; then boot_s="<$(elapsed "$t_boot")"; fi
qpid=
for p in "${tpids[@]}"; do wait "$p" 2>/dev/null || true; done
tpids=()
total_s=$(elapsed "$t_start")
cp "$run/console.log" "$vmdir/console-last.log" 2>/dev/null || true

if [ -z "$fail" ] && [ ! -s "$run/status" ]; then
  fail="the VM died: no exit status was written (QEMU exit code $qrc)"
fi
if [ -n "$fail" ]; then
  {
    echo "$prog: $fail"
    echo "$prog: QEMU output:"; sed 's/^/  /' "$run/qemu.log"
    echo "$prog: last lines of the guest console ($run/console.log):"
    tail -n 40 "$run/console.log" 2>/dev/null | sed 's/^/  /'
  } >&2
  exit 125
fi
rc=$(cat "$run/status")
case $rc in ''|*[!0-9]*) die "unreadable exit status '$rc' in $run/status" ;; esac
note "VM ready after ${boot_s:-?} s, total ${total_s} s (kernel $kver), command status $rc"
rm -rf "$run"
# Keep only the newest few run folders of failed runs.
{ ls -1dt "$vmdir"/runs/run.* 2>/dev/null || true; } | tail -n +11 | xargs -r rm -rf
exit "$rc"
