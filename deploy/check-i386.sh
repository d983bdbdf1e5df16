#!/usr/bin/env bash
# The robot's own software stack, for real: a Debian bookworm i386 root (debootstrap, Debian's
# packages), robotd installed into it by deploy/install.sh, then, inside it,
# deploy/check_stack.py: the versions found, `robotd --version`, `python3 -m robotd --version`,
# `robotd hal check --hal sim://pbig`, a 2000-tick `robotd run --fast`, its wall time and peak
# RSS against a bare `import numpy, cv2, zmq, msgpack, serial`, the start-up of every command,
# and a real-time run confined to 10 % of one core by a CPU cgroup (the VIA C3's budget).
#
#   sudo deploy/check-i386.sh [options]
#
#   --root DIR        where the i386 root lives (default /var/cache/robotd-i386/root); kept
#                     between runs, so a second run downloads nothing but apt's indexes
#   --mirror URL      Debian mirror (default: the one this machine's apt uses, else
#                     http://deb.debian.org/debian)
#   --refresh         rebuild the root from scratch (the .debs stay cached beside it)
#   --ticks N         ticks of the --fast run (default 2000)
#   --budget-ticks N  ticks of the real-time run under the CPU budget (default 600: 60 s)
#   --cpu-pct P       the budget, percent of one core (default 10)
#   --cpu-period-us U the cgroup's period (default 100000, the CFS and systemd CPUQuota= one)
#   --no-budget       skip the real-time run
#   --tests           also run the test suite inside the root, on Debian's i386 packages
#   --host-cpu        let numpy and OpenCV use every instruction set of this machine (default:
#                     only those of the robot's class of CPU, SSE2 and SSE3, see below)
#   --json FILE       also write the whole report as JSON
#
# Needs root (debootstrap, chroot, mounts, cgroups) and ~1.5 GB of disk.  i386 binaries run on
# an x86-64 kernel natively; `setarch i686` makes uname say so.  Everything mounted inside the
# root is unmounted on exit, also after a failure or Ctrl-C.  Not part of `make test`: it
# downloads a Debian system (about 280 MB the first time).
set -euo pipefail

src=$(cd "$(dirname "$0")/.." && pwd)
root=/var/cache/robotd-i386/root
mirror=""
refresh=0
ticks=2000
budget_ticks=600
cpu_pct=10
cpu_period_us=100000
budget=1
tests=0
host_cpu=0
json_out=""
suite=bookworm

die() { echo "check-i386: $*" >&2; exit 2; }
note() { echo "check-i386: $*" >&2; }
while [ $# -gt 0 ]; do
  case "$1" in
    --root) root=${2:?}; shift ;;
    --mirror) mirror=${2:?}; shift ;;
    --refresh) refresh=1 ;;
    --ticks) ticks=${2:?}; shift ;;
    --budget-ticks) budget_ticks=${2:?}; shift ;;
    --cpu-pct) cpu_pct=${2:?}; shift ;;
    --cpu-period-us) cpu_period_us=${2:?}; shift ;;
    --no-budget) budget=0 ;;
    --tests) tests=1 ;;
    --host-cpu) host_cpu=1 ;;
    --json) json_out=${2:?}; shift ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
    *) die "unknown option $1 (see --help)" ;;
  esac
  shift
done
for n in "$ticks" "$budget_ticks" "$cpu_pct" "$cpu_period_us"; do
  [[ "$n" =~ ^[1-9][0-9]*$ ]] || die "expected a positive whole number, got '$n'"
done
[ "$cpu_pct" -le 100 ] || die "--cpu-pct must be at most 100"
[ "$(id -u)" = 0 ] || die "run as root (debootstrap, chroot, mounts and cgroups need it)"
[ "$(uname -m)" = x86_64 ] || [ "$(uname -m)" = i686 ] || die "needs an x86 kernel"
root=$(realpath -m "$root")
case "$root" in /|/usr|/var|/home|/tmp) die "refusing --root $root" ;; esac
cache=$(dirname "$root")

# --- the i386 root ---------------------------------------------------------------------------
if [ -z "$mirror" ]; then
  # The Debian mirror this machine's apt already uses (deb822 or one-line sources).
  mirror=$(grep -hsE '^(URIs:|deb )' /etc/apt/sources.list /etc/apt/sources.list.d/*.list \
             /etc/apt/sources.list.d/*.sources 2>/dev/null \
           | grep -oE 'https?://[^ ]+/debian/?( |$)' | grep -v security | head -n1 | tr -d ' ' \
           || true)
  mirror=${mirror:-http://deb.debian.org/debian}
fi
mirror=${mirror%/}

mounts=()   # what we mounted, in order; unmounted in reverse
cgroup=""   # the cgroup we made
# shellcheck disable=SC2317  # (invoked by the trap)
cleanup() {
  local status=$? proc i
  # Processes still running inside the root are ours (Ctrl-C during a run): end them by pid.
  for proc in /proc/[0-9]*; do
    if [ "$(readlink "$proc/root" 2>/dev/null)" = "$root" ]; then
      kill -TERM "${proc#/proc/}" 2>/dev/null || true
    fi
  done
  for ((i = ${#mounts[@]} - 1; i >= 0; i--)); do
    umount "${mounts[i]}" 2>/dev/null || umount -l "${mounts[i]}" 2>/dev/null \
      || note "could not unmount ${mounts[i]}"
  done
  if [ -n "$cgroup" ] && [ -d "$cgroup" ]; then rmdir "$cgroup" 2>/dev/null || true; fi
  exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

ensure_host_tool() {  # command, Debian package
  command -v "$1" >/dev/null 2>&1 && return 0
  note "installing $2 on this machine (apt)"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "$2" >/dev/null \
    || { apt-get update -q >/dev/null && DEBIAN_FRONTEND=noninteractive \
           apt-get install -y -q --no-install-recommends "$2" >/dev/null; } \
    || die "cannot install $2"
}
ensure_host_tool debootstrap debootstrap
ensure_host_tool setarch util-linux

if mount | grep -q " on $root/"; then
  die "something is still mounted under $root (another check running?): see \`mount | grep $root\`"
fi
if [ "$refresh" = 1 ] || [ ! -e "$root/.robotd-debootstrap-complete" ]; then
  [ -e "$root" ] && { note "removing the old or unfinished root $root"; rm -rf --one-file-system "$root"; }
  mkdir -p "$root" "$cache/debs"
  note "debootstrap $suite i386 from $mirror into $root (a few minutes, the first time)"
  start=$(date +%s)
  debootstrap --arch=i386 --variant=minbase --cache-dir="$cache/debs" "$suite" "$root" "$mirror" \
    > "$cache/debootstrap.log" 2>&1 \
    || { tail -n 20 "$cache/debootstrap.log" >&2; die "debootstrap failed (log: $cache/debootstrap.log)"; }
  touch "$root/.robotd-debootstrap-complete"
  note "debootstrap done in $(( $(date +%s) - start )) s"
else
  note "reusing the i386 root in $root (--refresh to rebuild it)"
fi

in_root() {  # run a command inside the root, as an i686 machine, with a clean environment
  setarch i686 chroot "$root" /usr/bin/env -i PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    HOME=/root LANG=C.UTF-8 LC_ALL=C.UTF-8 TERM="${TERM:-dumb}" DEBIAN_FRONTEND=noninteractive \
    "${cpu_env[@]}" "$@"
}
mount_in_root() {  # type-or-bind, source, target below the root
  local target="$root$3"
  mkdir -p "$target"
  if [ "$1" = bind ]; then mount --bind "$2" "$target"; else mount -t "$1" "$2" "$target"; fi
  mounts+=("$target")
}
mount_in_root proc proc /proc
mount_in_root sysfs sysfs /sys
mount_in_root bind /dev /dev
mount_in_root bind /dev/pts /dev/pts
mount_in_root tmpfs tmpfs /dev/shm
mount_in_root tmpfs tmpfs /run   # a fresh /run: no host systemd, so install.sh starts nothing
cp -L /etc/resolv.conf "$root/etc/resolv.conf"

# The robot's apt sources; a policy that starts no services inside the root.
sources="deb $mirror $suite main
deb $mirror $suite-updates main
deb ${mirror%/debian}/debian-security $suite-security main"
case "$mirror" in *deb.debian.org*|*ftp.*.debian.org*) ;; *)
  sources="deb $mirror $suite main
deb $mirror $suite-updates main" ;;  # a mirror may not carry security: leave it out
esac
updated=$root/var/lib/apt/.robotd-updated  # when this script last ran apt-get update
if [ "$(cat "$root/etc/apt/sources.list" 2>/dev/null)" != "$sources" ]; then
  printf '%s\n' "$sources" > "$root/etc/apt/sources.list"
  rm -f "$updated"
fi
printf '#!/bin/sh\nexit 101\n' > "$root/usr/sbin/policy-rc.d"
chmod 0755 "$root/usr/sbin/policy-rc.d"
# Keep the downloaded .debs in the root: a --refresh or a later run needs no download.
echo 'Binary::apt::APT::Keep-Downloaded-Packages "true";' > "$root/etc/apt/apt.conf.d/90robotd-keep"
cpu_env=()
if [ "$refresh" = 1 ] || [ -z "$(find "$updated" -mmin -1440 2>/dev/null)" ]; then
  note "apt-get update in the root"  # at most daily: only the indexes, and only if changed
  in_root apt-get update -q >/dev/null || die "apt-get update failed in the root"
  touch "$updated"
fi

# --- robotd, by the project's own install script ----------------------------------------------
note "copying the source tree to /usr/src/robotd and running deploy/install.sh in the root"
rm -rf "$root/usr/src/robotd"
mkdir -p "$root/usr/src/robotd"
if git -C "$src" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  # Tracked and untracked files, not what .gitignore keeps out (venvs, caches, builds).
  (cd "$src" && git ls-files -z -co --exclude-standard | tar --null -T - -cf -) \
    | tar -C "$root/usr/src/robotd" -xf -
else
  tar -C "$src" --exclude='./.venv*' --exclude=./.git --exclude='*/__pycache__' \
    --exclude='./*.egg-info' --exclude=./build -cf - . | tar -C "$root/usr/src/robotd" -xf -
fi
rm -f "$root/etc/robotd/robotd.toml"  # install.sh never overwrites one: check today's example
install_log=$cache/install.log
in_root /bin/sh /usr/src/robotd/deploy/install.sh > "$install_log" 2>&1 \
  || { tail -n 20 "$install_log" >&2; die "deploy/install.sh failed in the root (log: $install_log)"; }
note "$(tail -n 1 "$install_log")"
if [ "$tests" = 1 ]; then
  in_root apt-get install -y -q --no-install-recommends python3-pytest python3-hypothesis \
    python3-pytest-timeout python3-pytest-xdist >/dev/null || die "cannot install pytest in the root"
fi

# --- the robot's CPU -----------------------------------------------------------------------------
# A VIA C3/C7-class CPU has SSE2 and SSE3 at most (and older C3s no SSE2, which Debian's numpy
# needs: see the qemu probe below).  numpy and OpenCV dispatch to AVX/AVX-512 here unless told
# not to; on this class of host Debian i386's numpy 1.24.2 even divides int32 arrays wrongly on
# its AVX-512 path.  So by default the check runs with the robot's instruction sets only.
if [ "$host_cpu" = 0 ]; then
  cpu_env=("NPY_DISABLE_CPU_FEATURES=SSSE3 SSE41 POPCNT SSE42 AVX F16C FMA3 AVX2 AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL"
           "OPENCV_CPU_DISABLE=SSE4.1,SSE4.2,POPCNT,FP16,AVX,AVX2")
  cpu_note="numpy and OpenCV limited to SSE2/SSE3 (the robot's CPU class; --host-cpu lifts it)"
else
  cpu_note="numpy and OpenCV use every instruction set of this machine (--host-cpu)"
fi
note "$cpu_note"

sse2_note=""
if command -v qemu-i386-static >/dev/null 2>&1; then
  # An older C3 has SSE but no SSE2, like a Pentium III: does Debian's numpy import there?
  install -m 0755 "$(command -v qemu-i386-static)" "$root/usr/local/bin/qemu-i386-static"
  for cpu in pentium3 n270; do
    line=$(timeout 300 chroot "$root" /usr/bin/env -i PATH=/usr/bin:/bin /usr/local/bin/qemu-i386-static \
             -cpu "$cpu" /usr/bin/python3 -c 'import numpy; print("import numpy: ok")' 2>&1 \
           | grep -E 'ok|SSE|Error' | tr '\n' ' ' | sed 's/  */ /g' || true)
    sse2_note+="  qemu -cpu $cpu: ${line:-no answer}"$'\n'
  done
else
  sse2_note="  (install qemu-user-static to check whether numpy imports on a CPU without SSE2)"$'\n'
fi

# --- the CPU budget: a cgroup of cpu_pct % of one core ---------------------------------------
check_args=(--ticks "$ticks" --json /tmp/robotd-check.json)
if [ "$budget" = 1 ]; then
  quota_us=$(( cpu_period_us * cpu_pct / 100 ))
  if [ -f /sys/fs/cgroup/cpu/cpu.cfs_quota_us ]; then  # cgroup v1
    cgroup=/sys/fs/cgroup/cpu/robotd-i386-check.$$
    mkdir "$cgroup"
    echo "$cpu_period_us" > "$cgroup/cpu.cfs_period_us"
    echo "$quota_us" > "$cgroup/cpu.cfs_quota_us"
    budget_note="cgroup v1 cpu.cfs_quota_us $quota_us / cfs_period_us $cpu_period_us ($cpu_pct % of one core)"
  else  # cgroup v2: the unified hierarchy (hybrid) or the only one
    v2=""
    for dir in /sys/fs/cgroup/unified /sys/fs/cgroup; do
      if grep -qw cpu "$dir/cgroup.controllers" 2>/dev/null; then v2=$dir; break; fi
    done
    [ -n "$v2" ] || die "no cgroup with the cpu controller (v1 cpu or v2 cpu.max); try --no-budget"
    grep -qw cpu "$v2/cgroup.subtree_control" || echo +cpu > "$v2/cgroup.subtree_control"
    cgroup=$v2/robotd-i386-check.$$
    mkdir "$cgroup"
    echo "$quota_us $cpu_period_us" > "$cgroup/cpu.max"
    budget_note="cgroup v2 cpu.max \"$quota_us $cpu_period_us\" ($cpu_pct % of one core)"
  fi
  mount_in_root bind "$cgroup" /run/robotd-cgroup
  check_args+=(--cgroup /run/robotd-cgroup --budget-ticks "$budget_ticks" --budget-note "$budget_note")
fi

# --- the check itself ---------------------------------------------------------------------------
echo "== robotd i386 check: Debian $suite i386 root $root, mirror $mirror"
echo "  $cpu_note"
printf '%s' "$sse2_note"
status=0
in_root /opt/robotd/bin/python3 /usr/src/robotd/deploy/check_stack.py "${check_args[@]}" || status=1
if [ -n "$json_out" ]; then cp "$root/tmp/robotd-check.json" "$json_out"; fi

if [ "$tests" = 1 ]; then
  echo "== the test suite in the root (Debian's i386 packages; no gymnasium there)"
  start=$(date +%s)
  # shellcheck disable=SC2016  # expanded by the shell inside the root
  in_root /bin/sh -c 'cd /usr/src/robotd && /opt/robotd/bin/python3 -m pytest -q -n 2 \
      -p no:cacheprovider --ignore tests/sim_hal/test_sim_gym.py > /tmp/robotd-tests.log 2>&1
      code=$?; tail -n 15 /tmp/robotd-tests.log; exit $code' || status=1
  echo "  $(( $(date +%s) - start )) s"
fi
if [ "$status" = 0 ]; then echo "robotd i386 check: PASS"; else echo "robotd i386 check: FAIL"; fi
exit "$status"
