#!/bin/sh
# Build the patched simulator library the harness links statically:
# firmware/sim/build/simavr/simavr/obj-<triplet>/libsimavr.a
#
# Gets Debian bookworm's simavr 1.6 source package (apt-get source, from a
# deb-src entry signed by the Debian archive keyring), applies our patch
# patches/avr_twi-timing-and-status.patch (see ../shared/design/SIMAVR-NOTES.md,
# pitfall 1) and builds libsimavr.a only (the full build fails on gcc 12
# -Werror in run_avr.c). Everything fetched or built stays under
# firmware/sim/build/ (git-ignored); only this script and the patch are ours.
#
# Idempotent: a stamp holding the patch's checksum makes a second run a
# fast no-op; a changed patch rebuilds from a fresh copy of the source.
set -eu

here=$(cd "$(dirname "$0")" && pwd)
build="$here/build"
patch_file="$here/patches/avr_twi-timing-and-status.patch"
src_dir="$build/simavr"
stamp="$build/simavr.stamp"
version="1.6+dfsg"

want=$(cat "$patch_file" "$0" | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] \
    && [ -n "$(find "$src_dir/simavr" -name libsimavr.a -path '*obj-*' 2>/dev/null)" ]; then
    exit 0
fi

mkdir -p "$build/download"
if ! ls "$build"/download/simavr-"$version"/simavr/sim/avr_twi.c >/dev/null 2>&1; then
    # A deb-src entry for bookworm main, signed by the archive keyring.
    list=/etc/apt/sources.list.d/groundstation-deb-src.sources
    if ! grep -rqs "deb-src" /etc/apt/sources.list /etc/apt/sources.list.d/; then
        if [ "$(id -u)" -ne 0 ]; then
            echo "build-simavr: need a deb-src entry for bookworm main (run as root once)" >&2
            exit 1
        fi
        cat > "$list" <<'EOF'
Types: deb-src
URIs: http://deb.debian.org/debian
Suites: bookworm
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
        apt-get update -qq
    fi
    command -v dpkg-source >/dev/null || {
        echo "build-simavr: dpkg-source missing (apt-get install dpkg-dev)" >&2
        exit 1
    }
    echo "build-simavr: fetching Debian's simavr $version source"
    (cd "$build/download" && apt-get source -qq "simavr=$version-3" >/dev/null 2>&1) || (
        cd "$build/download" && apt-get source -qq simavr >/dev/null
    )
fi
orig=$(ls -d "$build"/download/simavr-"$version" 2>/dev/null | head -n1)
if [ -z "$orig" ] || [ ! -f "$orig/simavr/sim/avr_twi.c" ]; then
    echo "build-simavr: apt-get source simavr gave no source tree under $build/download" >&2
    exit 1
fi

echo "build-simavr: patching and building libsimavr.a"
rm -rf "$src_dir"
cp -a "$orig" "$src_dir"
(cd "$src_dir" && patch -s -p1 < "$patch_file")
# Static library only, optimised; -j2 on our 2 cores. Debian's build patch
# drops the "config" and "libsimavr"-without-.so targets: the core list
# (cores.deps) is an included makefile that make regenerates itself, and the
# archive is built by its own path.
obj="obj-$(${CC:-cc} -dumpmachine)"
nice make -s -C "$src_dir/simavr" RELEASE=1 obj >/dev/null
nice make -s -C "$src_dir/simavr" RELEASE=1 -j2 "$obj/libsimavr.a" >/dev/null
lib=$(find "$src_dir/simavr" -name libsimavr.a -path '*obj-*' | head -n1)
if [ -z "$lib" ]; then
    echo "build-simavr: the build produced no libsimavr.a" >&2
    exit 1
fi
echo "$want" > "$stamp"
echo "build-simavr: $lib"
