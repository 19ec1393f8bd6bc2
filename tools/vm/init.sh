#!/bin/busybox sh
# /init of the vm_run.sh initramfs (PLATFORM "SocketCAN"): loads the preloaded modules,
# mounts the host root read-only and the shared folders read-write over virtio-9p,
# chroots into the host root with lo (+ multicast route) and vcan0 up, runs the command
# script the host wrote, stores its exit status in the shared run folder, powers off.
# Parameters come on the kernel command line: vmrun.repo= vmrun.work= vmrun.run=.
# Any failure here leaves no status file, which the host reports as "the VM died".
/bin/busybox mkdir -p /bin /sbin /usr/bin /usr/sbin /proc /sys /dev /newroot
/bin/busybox --install -s
export PATH=/bin:/sbin:/usr/bin:/usr/sbin

mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
exec </dev/console >/dev/console 2>&1

say() { echo "vmrun-init: $*"; }
die() { say "FATAL: $*"; sync; poweroff -f; sleep 5; exit 1; }

say "loading modules"
while read -r m; do
  [ -n "$m" ] || continue
  insmod "/modules/$m.ko" || die "insmod $m failed"
done </modules/order

repo=; work=; run=
for a in $(cat /proc/cmdline); do
  case $a in
    vmrun.repo=*) repo=${a#vmrun.repo=} ;;
    vmrun.work=*) work=${a#vmrun.work=} ;;
    vmrun.run=*) run=${a#vmrun.run=} ;;
  esac
done
[ -n "$repo" ] && [ -n "$run" ] || die "vmrun.repo / vmrun.run missing on the command line"

# msize: larger 9p messages make reading Python's many small files noticeably faster.
opts=trans=virtio,version=9p2000.L,msize=512000
mount -t 9p -o "$opts,ro,cache=loose" hostroot /newroot || die "mount host root"
# System mounts first, so a share below /tmp is not hidden by the tmpfs.
mount -t proc proc /newroot/proc
mount -t sysfs sysfs /newroot/sys
mount -t devtmpfs devtmpfs /newroot/dev
mkdir -p /newroot/dev/pts /newroot/dev/shm 2>/dev/null
mount -t devpts devpts /newroot/dev/pts
mount -t tmpfs tmpfs /newroot/dev/shm
mount -t tmpfs tmpfs /newroot/tmp || die "mount /tmp"
mount -t tmpfs tmpfs /newroot/run
# The read-write shares; a work folder that contains the repo is mounted first.
shares="repo:$repo"
if [ -n "$work" ]; then
  case $repo/ in
    "$work"/*) shares="work:$work repo:$repo" ;;
    *) shares="repo:$repo work:$work" ;;
  esac
fi
for s in $shares; do
  mkdir -p "/newroot${s#*:}" 2>/dev/null   # needed only under a tmpfs such as /tmp
  mount -t 9p -o "$opts,cache=none" "${s%%:*}" "/newroot${s#*:}" || die "mount ${s#*:}"
done
[ -d "/newroot$run" ] || die "run folder $run not visible in the guest"

# The host's iproute2 (busybox ip cannot create vcan links).
ip=/sbin/ip
[ -x "/newroot/usr/sbin/ip" ] && ip=/usr/sbin/ip
chroot /newroot $ip link set lo up || die "lo up"
chroot /newroot $ip route add 224.0.0.0/4 dev lo || die "multicast route"
chroot /newroot $ip link add dev vcan0 type vcan || die "create vcan0"
chroot /newroot $ip link set vcan0 up || die "vcan0 up"

say "ready, running command"
: >"/newroot$run/booted"
chroot /newroot /bin/bash "$run/cmd.sh" >>"/newroot$run/stdout" 2>>"/newroot$run/stderr" </dev/null
rc=$?
echo "$rc" >"/newroot$run/status.tmp" && mv "/newroot$run/status.tmp" "/newroot$run/status"
say "command exited with status $rc"
sync
poweroff -f
sleep 10
