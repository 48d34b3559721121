#!/usr/bin/env bash
# Make sure a headless OpenGL backend for MuJoCo is present: EGL on Mesa (default) or OSMesa.
# Installs the Debian packages when run as root with apt-get; otherwise says in one line what to install.
set -u
backend="${MUJOCO_GL:-egl}"
case "$backend" in
  egl)    libs="libEGL.so.1 libOpenGL.so.0"; pkgs="libegl1 libopengl0 libgl1-mesa-dri libegl-mesa0" ;;
  osmesa) libs="libOSMesa.so"; pkgs="libosmesa6" ;;
  *)      exit 0 ;;  # glfw or a user's own choice: nothing we can check here
esac
missing=0
for l in $libs; do ldconfig -p 2>/dev/null | grep -q "$l" || missing=1; done
# Mesa's software rasteriser lives in the DRI drivers; EGL without it finds no device.
if [ "$backend" = egl ]; then
  dri=0
  for f in /usr/lib/*/dri/swrast_dri.so /usr/lib/*/dri/kms_swrast_dri.so /usr/lib/*/dri/libdril_dri.so /usr/lib/dri/swrast_dri.so; do
    [ -e "$f" ] && dri=1
  done
  [ "$dri" = 1 ] || missing=1
fi
[ "$missing" = 0 ] && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "setup: installing headless GL libraries for MUJOCO_GL=$backend: $pkgs"
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $pkgs) >/dev/null || {
    echo "setup: could not install $pkgs; install them (Debian/Ubuntu: apt-get install $pkgs) and retry" >&2; exit 1; }
else
  echo "setup: MuJoCo needs headless GL for MUJOCO_GL=$backend: install $pkgs (Debian/Ubuntu: sudo apt-get install $pkgs)" >&2
  exit 1
fi
