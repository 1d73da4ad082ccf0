#!/usr/bin/env bash
# cmake --install puts the library, the CLI, the header, the documentation and the manual page under
# the prefix. Usage: check_install.sh BUILD_DIR
set -euo pipefail
build=$1
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
cmake --install "$build" --prefix "$T" >/dev/null
missing=0
for f in bin/vtdyn include/vtdyn/vtdyn.h share/man/man1/vtdyn.1 \
         share/doc/vtdyn/README.md share/doc/vtdyn/model.md share/doc/vtdyn/scene-format.md share/doc/vtdyn/cli.md \
         share/doc/vtdyn/api.md share/doc/vtdyn/accuracy.md share/doc/vtdyn/performance.md share/doc/vtdyn/design.md \
         share/doc/vtdyn/img/accuracy-dynamics.png share/doc/vtdyn/LICENSE.example-robot-data share/doc/vtdyn/LICENSE.rbd-benchmarks; do
  [ -s "$T/$f" ] || { echo "check_install: $f is not installed" >&2; missing=1; }
done
ls "$T"/lib*/libvtdyn.so.* >/dev/null 2>&1 || { echo "check_install: libvtdyn.so is not installed" >&2; missing=1; }
[ "$missing" = 0 ] || exit 1
# the installed manual page is the CLI's own: it lists the options the installed vtdyn documents
grep -q '^\.TH VTDYN 1' "$T/share/man/man1/vtdyn.1" || { echo "check_install: vtdyn.1 is not a manual page" >&2; exit 1; }
for o in threads effect state integrator stabilization flex-damping; do
  grep -qF -- "$(printf '%s' "--$o" | sed 's/-/\\-/g')" "$T/share/man/man1/vtdyn.1" || { echo "check_install: vtdyn.1 lacks --$o" >&2; exit 1; }
done
if command -v man >/dev/null; then
  MANWIDTH=80 man -l "$T/share/man/man1/vtdyn.1" 2>/dev/null | grep -q "vtdyn simulate SCENE" || { echo "check_install: man cannot render vtdyn.1" >&2; exit 1; }
fi
echo "check_install: library, CLI, header, docs/ and the manual page installed under the prefix"
