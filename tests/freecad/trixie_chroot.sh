#!/bin/sh
# Build (once) a Debian trixie chroot with FreeCAD 1.0 and run a command in it with the
# checkout, its venv and the venv's base Python bind-mounted at the same paths.
#   tests/freecad/trixie_chroot.sh build          # idempotent, ~3 min and 2.5 GB the first time
#   tests/freecad/trixie_chroot.sh run CMD ...    # mounts, runs CMD inside, unmounts
# Needs root (debootstrap, mount, chroot). CHROOT overrides the cache folder.
set -eu
PATH="$PATH:/usr/sbin:/sbin"  # chroot, debootstrap, mountpoint live there
CHROOT=${CHROOT:-/var/cache/blade_cam/trixie}
REPO=$(cd "$(dirname "$0")/../.." && pwd)
STAMP="$CHROOT/.freecad-ok"

build() {
  [ -f "$STAMP" ] && return 0
  command -v debootstrap >/dev/null || {
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
      apt-get install -y -qq --no-install-recommends debootstrap >/dev/null; }
  mkdir -p "$CHROOT"
  [ -x "$CHROOT/usr/bin/apt-get" ] || debootstrap --variant=minbase trixie "$CHROOT"
  mountpoint -q "$CHROOT/proc" || mount -t proc proc "$CHROOT/proc"
  chroot "$CHROOT" sh -c 'apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
    apt-get install -y -qq --no-install-recommends freecad-python3 python3-numpy >/dev/null'
  umount "$CHROOT/proc"
  chroot "$CHROOT" sh -c 'command -v freecadcmd' >/dev/null
  touch "$STAMP"
}

bind() {  # bind $1 at the same path inside the chroot (read-only sources are fine rw here)
  [ -e "$1" ] || return 0
  mkdir -p "$CHROOT$1"
  mountpoint -q "$CHROOT$1" || mount --bind "$1" "$CHROOT$1"
  MOUNTED="$CHROOT$1 $MOUNTED"
}

run() {
  build
  MOUNTED=""
  trap 'for m in $MOUNTED; do umount -l "$m" 2>/dev/null || true; done' EXIT
  mountpoint -q "$CHROOT/proc" || { mount -t proc proc "$CHROOT/proc"; MOUNTED="$CHROOT/proc"; }
  bind /dev
  bind /tmp
  bind "$REPO"
  base=$("$REPO/.venv/bin/python" -c 'import sys; print(sys.base_prefix)')
  case "$base" in
    /usr|/usr/local|/) # a system Python: bind its library folder and interpreter only
      ver=$("$REPO/.venv/bin/python" -c 'import sys; print("python%d.%d" % sys.version_info[:2])')
      bind "$base/lib/$ver"
      [ -e "$CHROOT$base/bin/$ver" ] || { touch "$CHROOT$base/bin/$ver"; }
      mountpoint -q "$CHROOT$base/bin/$ver" || mount --bind "$base/bin/$ver" "$CHROOT$base/bin/$ver"
      MOUNTED="$CHROOT$base/bin/$ver $MOUNTED" ;;
    *) bind "$base" ;;
  esac
  # an editable install elsewhere than the checkout (a worktree) is reached by its path
  for p in $("$REPO/.venv/bin/python" -c 'import blade_cam, os; print(os.path.dirname(os.path.dirname(blade_cam.__file__)))'); do
    bind "$p"
  done
  chroot "$CHROOT" env PATH=/usr/bin:/bin "$@"
}

case "${1:-}" in
  build) build ;;
  run) shift; run "$@" ;;
  *) echo "usage: $0 build | run CMD..." >&2; exit 2 ;;
esac
