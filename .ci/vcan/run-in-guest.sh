#!/usr/bin/env bash
# Run a command with a REAL SocketCAN interface vcan0 available.
#
#   .ci/vcan/run-in-guest.sh CMD [ARGS...]
#   e.g. .ci/vcan/run-in-guest.sh python -m pytest -m socketcan tests/thrusters/test_socketcan.py
#
# 1. If the host kernel can provide vcan0 (it exists already, or `modprobe vcan` + `ip link add`
#    work), CMD simply runs on the host.
# 2. Otherwise (our CI/dev machines: the kernel is built without CONFIG_CAN) a throw-away qemu
#    guest is booted with software emulation and a stock Debian kernel (which has CAN, vcan and
#    9p as modules). The guest mounts the host's / over virtio-9p, chroots into it, creates vcan0
#    and runs CMD in the same directory, with the same PATH/HOME/python as the caller. The guest
#    console is streamed to stdout; the guest prints `AUV_GUEST_EXIT=<n>` and powers off, and this
#    script exits with <n>.
#
# In both cases CMD sees AUV_REQUIRE_VCAN=1 in its environment (tests should then fail rather
# than skip when vcan0 is missing). CMD's stdin is /dev/null in the guest.
#
# Exit status: CMD's status; 124 if the guest timed out; 125 if the guest never reported one
# (boot failure, missing module, ...) or the preparation failed.
#
# Needs root on a Debian 12 machine; packages come from the configured apt sources:
# qemu-system-x86 and cpio are installed if missing; the kernel package (and busybox-static, unless
# it is installed) are only downloaded and unpacked into the cache, never installed.
#
# Environment knobs (all optional):
#   AUV_VCAN_TIMEOUT     seconds before the guest is killed                 (default 900)
#   AUV_VCAN_KERNEL_PKG  Debian kernel package       (default linux-image-6.1.0-58-amd64; if it
#                        has left the archive, the newest linux-image-6.1.0-NN-amd64 is used)
#   AUV_VCAN_CACHE       cache directory              (default <repo>/.ci/cache/vcan, git-ignored)
#   AUV_VCAN_MEM / AUV_VCAN_SMP   guest memory / CPUs                       (default 2G / 2)
#   AUV_VCAN_FORCE_GUEST=1        use the guest even if the host could make vcan0
#   AUV_VCAN_VERBOSE=1            show the guest kernel's boot messages
#   AUV_VCAN_PASS_ENV="A B"       extra environment variables to pass into the guest
#                                 (PATH, HOME, LANG, VIRTUAL_ENV, PYTHON*, PYENV_*, PYTEST_ADDOPTS,
#                                 CI and every AUV_* variable are passed anyway)
set -euo pipefail

log() { printf 'run-in-guest: %s\n' "$*" >&2; }
die() { log "ERROR: $*"; exit 125; }

[[ $# -gt 0 ]] || { sed -n '2,5p' "$0" >&2; exit 2; }

SCRIPT=$(readlink -f "${BASH_SOURCE[0]}")
REPO=$(cd "$(dirname "$SCRIPT")/../.." && pwd -P)
WORKDIR=$(pwd -P)      # CMD runs here, on the host or at the same path inside the guest

TIMEOUT=${AUV_VCAN_TIMEOUT:-900}
KERNEL_PKG=${AUV_VCAN_KERNEL_PKG:-linux-image-6.1.0-58-amd64}
CACHE=${AUV_VCAN_CACHE:-$REPO/.ci/cache/vcan}
MEM=${AUV_VCAN_MEM:-2G}
SMP=${AUV_VCAN_SMP:-2}

# Kernel modules for the guest, in insmod order (dependencies first).
MODULES=(virtio_ring virtio virtio_pci_legacy_dev virtio_pci_modern_dev virtio_pci
         netfs fscache 9pnet 9pnet_virtio 9p can can-raw can-dev vcan)

# ---------------------------------------------------------------------------------------------
# Path 1: the host kernel can do vcan itself (an ordinary Linux CI runner).
# ---------------------------------------------------------------------------------------------
host_has_vcan() {
    command -v ip >/dev/null || return 1
    if ip link show vcan0 >/dev/null 2>&1; then
        ip link set up vcan0 2>/dev/null || true
        return 0
    fi
    [[ $(id -u) -eq 0 ]] || return 1
    modprobe vcan 2>/dev/null || true       # may be built in; `ip link add` decides
    ip link add dev vcan0 type vcan 2>/dev/null && ip link set up vcan0
}

if [[ ${AUV_VCAN_FORCE_GUEST:-0} != 1 ]] && host_has_vcan; then
    log "host kernel $(uname -r) provides vcan0: running on the host: $*"
    export AUV_REQUIRE_VCAN=1
    exec "$@"
fi

# ---------------------------------------------------------------------------------------------
# Path 2: a qemu guest. First make sure the tools, the kernel and the initramfs are at hand.
# ---------------------------------------------------------------------------------------------
log "host kernel $(uname -r) cannot create vcan0: using a qemu guest (tcg emulation)"
[[ $(id -u) -eq 0 ]] || die "the qemu guest path needs root (apt, 9p passthrough of /)"
export DEBIAN_FRONTEND=noninteractive
mkdir -p "$CACHE"
# Serialise cache preparation between concurrent runs (released before the guest boots).
exec 9>"$CACHE/.lock"
flock 9

APT_UPDATED=0
apt_update_once() {
    [[ $APT_UPDATED == 1 ]] && return 0
    log "apt-get update"
    apt-get update -qq
    APT_UPDATED=1
}
# True if apt knows a downloadable candidate version of package $1.
apt_has() {
    local cand
    cand=$(apt-cache policy "$1" 2>/dev/null | sed -n 's/^ *Candidate: *//p')
    [[ -n $cand && $cand != "(none)" ]]
}
# apt-get install/download with one retry after `apt-get update` (stale or missing lists).
apt_retry() {
    "$@" || { apt_update_once && "$@"; }
}

# --- host tools: qemu and cpio are installed; busybox-static only unpacked if not installed ---
missing=()
command -v qemu-system-x86_64 >/dev/null || missing+=(qemu-system-x86)
command -v cpio >/dev/null || missing+=(cpio)
if [[ ${#missing[@]} -gt 0 ]]; then
    log "installing ${missing[*]}"
    apt_retry apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
for tool in qemu-system-x86_64 cpio gzip flock timeout dpkg; do
    command -v "$tool" >/dev/null || die "$tool not found"
done

is_static() { [[ -x $1 ]] && ! ldd "$1" >/dev/null 2>&1; }
if [[ $(dpkg-query -W -f='${Status}' busybox-static 2>/dev/null) == "install ok installed" ]] \
        && is_static /bin/busybox; then
    BUSYBOX=/bin/busybox
else
    # Not installed: unpack it into the cache rather than installing it (busybox-static
    # conflicts with the dynamically linked `busybox` package many systems use).
    BUSYBOX=$CACHE/busybox-static/bin/busybox
    if ! is_static "$BUSYBOX"; then
        log "downloading busybox-static into $CACHE"
        rm -rf "$CACHE/busybox-static" "$CACHE"/busybox-static_*.deb
        (cd "$CACHE" && apt_retry apt-get download -q -o APT::Sandbox::User=root busybox-static)
        dpkg -x "$CACHE"/busybox-static_*.deb "$CACHE/busybox-static"
        rm -f "$CACHE"/busybox-static_*.deb
        is_static "$BUSYBOX" || die "no static busybox in the busybox-static package"
    fi
fi

# --- the guest kernel: vmlinuz + the needed modules (decompressed), cached per package ---
newest_kernel_pkg() {   # highest linux-image-6.1.0-NN-amd64 the archive offers
    apt-cache search --names-only '^linux-image-6.1.0-[0-9]+-amd64$' \
        | awk '{print $1}' | sort -t- -k5,5n | tail -n1
}
kernel_cached() { [[ -f $CACHE/$1/ready ]]; }

if ! kernel_cached "$KERNEL_PKG"; then
    apt_has "$KERNEL_PKG" || apt_update_once
    if ! apt_has "$KERNEL_PKG"; then
        newest=$(newest_kernel_pkg)
        [[ -n $newest ]] || die "$KERNEL_PKG is not in the archive and no linux-image-6.1.0-NN-amd64 is"
        log "$KERNEL_PKG is no longer in the archive; using $newest instead"
        KERNEL_PKG=$newest
    fi
fi
KDIR=$CACHE/$KERNEL_PKG
if ! kernel_cached "$KERNEL_PKG"; then
    log "downloading $KERNEL_PKG (one-off, cached in $KDIR)"
    rm -rf "$KDIR" && mkdir -p "$KDIR/dl" "$KDIR/modules"
    (cd "$KDIR/dl" && apt_retry apt-get download -q -o APT::Sandbox::User=root "$KERNEL_PKG")
    log "unpacking $KERNEL_PKG"
    dpkg -x "$KDIR"/dl/*.deb "$KDIR/root"
    kver=$(basename "$(ls -d "$KDIR"/root/lib/modules/*/ | head -n1)")
    [[ -n $kver && -f $KDIR/root/boot/vmlinuz-$kver ]] || die "no vmlinuz in $KERNEL_PKG"
    cp "$KDIR/root/boot/vmlinuz-$kver" "$KDIR/vmlinuz"
    mdir=$KDIR/root/lib/modules/$kver
    for m in "${MODULES[@]}"; do
        # Module file names may use - or _ interchangeably; they may be compressed.
        pat=${m//[-_]/[-_]}
        f=$(find "$mdir/kernel" -regextype posix-extended \
                -regex ".*/${pat}\.ko(\.xz|\.zst|\.gz)?" | head -n1)
        if [[ -z $f ]]; then
            grep -Eq "/${pat}\.ko\$" "$mdir/modules.builtin" 2>/dev/null \
                || die "module $m is neither a module nor built into $kver"
            continue    # built in: nothing to load
        fi
        case $f in
            *.xz)  xz -dc "$f" 2>/dev/null || "$BUSYBOX" unxz -c "$f" ;;
            *.zst) zstd -dc "$f" ;;
            *.gz)  gzip -dc "$f" ;;
            *)     cat "$f" ;;
        esac >"$KDIR/modules/$m.ko"
        echo "$m" >>"$KDIR/modules/order"
    done
    echo "$kver" >"$KDIR/kver"
    rm -rf "$KDIR/root" "$KDIR/dl"     # keep only vmlinuz + the few modules (a few MB)
    touch "$KDIR/ready"
fi
KVER=$(cat "$KDIR/kver")

# --- the initramfs: static busybox, the modules, and /init (below) ---
# /init runs in the guest as PID 1: load modules, mount the host's / over 9p, chroot into it,
# create vcan0, run the job's command script, report its status, power off.
read -r -d '' GUEST_INIT <<'INIT' || true
#!/bin/busybox sh
/bin/busybox mkdir -p /proc /sys /dev /host /sbin /usr/bin /usr/sbin
/bin/busybox --install -s
mount -t devtmpfs devtmpfs /dev
exec </dev/console >/dev/console 2>&1
mount -t proc proc /proc
mount -t sysfs sysfs /sys
say() { echo "auv-guest: $*"; }
fail() { echo "AUV_GUEST_ERROR=$*"; sync; poweroff -f; sleep 60; }
say "kernel $(uname -r) up after $(cut -d' ' -f1 /proc/uptime) s"
job=$(sed -n 's/.* auv_job=\([^ ]*\).*/\1/p' /proc/cmdline)
[ -n "$job" ] || fail "no auv_job= on the kernel command line"
while read -r m; do
    insmod "/modules/$m.ko" || fail "insmod $m"
done </modules/order
mount -t 9p -o trans=virtio,version=9p2000.L,msize=512000,cache=loose hostroot /host \
    || fail "mounting the host root over 9p"
cp "/host$job/cmd.sh" /cmd.sh || fail "reading $job/cmd.sh"
mkdir -p /dev/pts /dev/shm
mount -o bind /proc /host/proc
mount -o bind /sys /host/sys
mount -o bind /dev /host/dev
mount -t devpts -o newinstance,ptmxmode=0666 devpts /host/dev/pts
# The host's /tmp stays visible (no tmpfs over it): CI clones may live under /tmp. Temporary
# files go to a tmpfs instead (9p cannot truncate an unlinked file, which pytest's capture does).
mount -t tmpfs -o mode=1777 tmpfs /host/dev/shm
export TMPDIR=/dev/shm
chroot /host /bin/sh -c 'ip link set lo up && ip link add dev vcan0 type vcan && ip link set up vcan0' \
    || fail "creating vcan0"
say "vcan0 is up; running the command (uptime $(cut -d' ' -f1 /proc/uptime) s)"
chroot /host /bin/bash "$job/cmd.sh"
rc=$?
echo "AUV_GUEST_EXIT=$rc"
sync
poweroff -f
sleep 60
INIT

key=$(printf '%s\n' "$GUEST_INIT" "$KVER" "$(sha256sum "$BUSYBOX" "$KDIR"/modules/*)" \
      | sha256sum | cut -c1-16)
INITRD=$KDIR/initramfs-$key.cpio.gz
if [[ ! -f $INITRD ]]; then
    log "building initramfs $INITRD"
    stage=$(mktemp -d "$CACHE/initramfs.XXXXXX")
    mkdir -p "$stage/bin" "$stage/modules"
    cp "$BUSYBOX" "$stage/bin/busybox"
    cp "$KDIR"/modules/* "$stage/modules/"
    printf '%s\n' "$GUEST_INIT" >"$stage/init"
    chmod 755 "$stage/init" "$stage/bin/busybox"
    (cd "$stage" && find . -print0 | cpio --null -o -H newc -R 0:0 --quiet) | gzip -1 >"$INITRD.tmp"
    mv "$INITRD.tmp" "$INITRD"
    rm -rf "$stage"
    find "$KDIR" -maxdepth 1 -name 'initramfs-*.cpio.gz' ! -path "$INITRD" -delete  # old ones
fi
flock -u 9

# ---------------------------------------------------------------------------------------------
# The job: CMD as a bash script (quoted with %q), read by the guest through 9p.
# ---------------------------------------------------------------------------------------------
JOB=$(mktemp -d /tmp/auv-vcan.XXXXXX)     # only [A-Za-z0-9/._]: safe on the kernel command line
trap 'rm -rf "$JOB"' EXIT

# Use the caller's python first in PATH (resolves pyenv shims, venvs) so the guest runs the
# very same interpreter without going through shim scripts.
pybin=""
if command -v python3 >/dev/null; then
    pybin=$(python3 -c 'import os, sys; print(os.path.dirname(sys.executable))' 2>/dev/null || true)
fi
guest_path=${pybin:+$pybin:}$PATH

{
    echo '# generated by run-in-guest.sh'
    printf 'cd -- %q || exit 125\n' "$WORKDIR"
    printf 'export PATH=%q\n' "$guest_path"
    for v in HOME USER LOGNAME LANG LC_ALL LC_CTYPE TZ CI VIRTUAL_ENV PYTHONPATH PYTHONHASHSEED \
             PYTHONDONTWRITEBYTECODE PYTHONWARNINGS PYENV_ROOT PYENV_VERSION PYTEST_ADDOPTS \
             $(compgen -e | grep '^AUV_' || true) ${AUV_VCAN_PASS_ENV:-}; do
        if [[ -v $v ]]; then printf 'export %s=%q\n' "$v" "${!v}"; fi
    done
    # The guest console is a tty: keep test output free of colour codes and wide enough.
    printf 'export TERM=dumb COLUMNS=%q AUV_REQUIRE_VCAN=1 AUV_IN_VCAN_GUEST=1\n' "${COLUMNS:-120}"
    printf 'exec'; printf ' %q' "$@"; printf ' </dev/null\n'
} >"$JOB/cmd.sh"

# ---------------------------------------------------------------------------------------------
# Boot. /dev/kvm may exist, but KVM guests hang on these machines: always emulate (tcg).
# ---------------------------------------------------------------------------------------------
append="console=ttyS0 panic=-1 auv_job=$JOB"
[[ ${AUV_VCAN_VERBOSE:-0} == 1 ]] || append="quiet loglevel=3 $append"
log "booting $KERNEL_PKG (kernel $KVER), ${MEM} RAM, $SMP CPUs, timeout ${TIMEOUT}s; command: $*"
start=$SECONDS
set +e
timeout --foreground -k 10 "$TIMEOUT" \
    qemu-system-x86_64 -accel tcg -cpu max -m "$MEM" -smp "$SMP" \
        -nographic -monitor none -serial stdio -no-reboot -nic none \
        -kernel "$KDIR/vmlinuz" -initrd "$INITRD" -append "$append" \
        -virtfs local,path=/,mount_tag=hostroot,security_model=passthrough,id=hostroot,multidevs=remap \
        </dev/null 2>&1 | sed -u -e 's/\x1b\[[0-9;?]*[A-Za-z]//g; s/\x1bc//g; s/\r$//' \
    | tee "$JOB/console.log"      # (stripped of SeaBIOS's terminal resets and of CRs)
status=("${PIPESTATUS[@]}")
set -e
elapsed=$((SECONDS - start))

rc=$(tr -d '\r' <"$JOB/console.log" | sed -n 's/^AUV_GUEST_EXIT=\([0-9][0-9]*\)$/\1/p' | tail -n1)
if [[ -n $rc ]]; then
    log "guest command exited with status $rc (guest wall time ${elapsed}s)"
    exit "$rc"
fi
if [[ ${status[0]} == 124 || ${status[0]} == 137 ]]; then
    log "ERROR: guest timed out after ${TIMEOUT}s (AUV_VCAN_TIMEOUT) without reporting an exit status"
    exit 124
fi
err=$(tr -d '\r' <"$JOB/console.log" | sed -n 's/^AUV_GUEST_ERROR=//p' | tail -n1)
log "ERROR: the guest never reported an exit status (qemu status ${status[0]}, ${elapsed}s)${err:+: $err}"
log "       re-run with AUV_VCAN_VERBOSE=1 to see the guest kernel's messages"
exit 125
