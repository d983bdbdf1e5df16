#!/bin/sh
# Install robotd on Debian (bookworm; i386 or amd64) from this source tree, using Debian's own
# python3-numpy, python3-opencv, python3-zmq, python3-serial, python3-msgpack, python3-systemd.
#
#   sudo deploy/install.sh [--no-apt] [--enable] [--prefix /opt/robotd]
#
# --no-apt   the Debian packages are already installed (offline installs, image builds)
# --enable   enable and start the service (skipped automatically inside a chroot)
set -eu
src=$(cd "$(dirname "$0")/.." && pwd)
prefix=/opt/robotd
use_apt=1
enable=0
while [ $# -gt 0 ]; do
  case "$1" in
    --no-apt) use_apt=0 ;;
    --enable) enable=1 ;;
    --prefix) prefix=$2; shift ;;
    *) echo "install.sh: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
[ "$(id -u)" = 0 ] || { echo "install.sh: run as root" >&2; exit 1; }

if [ "$use_apt" = 1 ]; then
  export DEBIAN_FRONTEND=noninteractive
  # python3-wheel: bookworm's setuptools 66 needs it to build robotd's wheel without build
  # isolation; adduser: the service user below (not in a minimal Debian).
  apt-get install -y --no-install-recommends python3 python3-venv python3-setuptools \
    python3-wheel adduser \
    python3-numpy python3-opencv python3-zmq python3-serial python3-msgpack python3-systemd
fi

# A venv that sees Debian's packages: robotd itself is the only thing pip installs, from
# this tree, with no index and no build isolation (setuptools comes from Debian too).
python3 -m venv --system-site-packages "$prefix"
"$prefix/bin/python3" -m pip install --quiet --no-deps --no-index --no-build-isolation \
  --disable-pip-version-check "$src"
ln -sf "$prefix/bin/robotd" /usr/local/bin/robotd

# The service user: static, in the groups that own the tty and the camera.
if ! getent passwd robotd >/dev/null; then
  mkdir -p /var/lib/robotd  # its home (owner and mode are set below)
  adduser --system --group --home /var/lib/robotd --no-create-home robotd >/dev/null
fi
for group in dialout video; do
  getent group "$group" >/dev/null && usermod -a -G "$group" robotd
done

install -d -m 0755 /etc/robotd /etc/robotd/clients.d
[ -e /etc/robotd/robotd.toml ] || install -m 0644 "$src/deploy/robotd.toml" /etc/robotd/robotd.toml
install -d -m 0755 /etc/systemd/system /etc/udev/rules.d
install -m 0644 "$src/deploy/robotd.service" /etc/systemd/system/robotd.service
install -m 0644 "$src/deploy/99-robotd.rules" /etc/udev/rules.d/99-robotd.rules
install -d -m 0750 -o robotd -g robotd /var/lib/robotd

# Inside a chroot (image builds, the i386 check) there is no running systemd to talk to.
if [ -d /run/systemd/system ] && command -v systemctl >/dev/null; then
  systemctl daemon-reload
  udevadm control --reload-rules 2>/dev/null || true
  if [ "$enable" = 1 ]; then systemctl enable --now robotd.service; fi
fi
echo "robotd $(/usr/local/bin/robotd --version | cut -d' ' -f2) installed in $prefix"
