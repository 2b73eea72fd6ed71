#!/bin/sh
# `make q2ded`: install Debian's yamagi-quake2-core (the q2ded dedicated server and
# baseq2/game.so) from the contrib component of the archive this machine already uses.
# Needs root; idempotent (nothing is done when the server is already installed).
set -eu
Q2DED=/usr/lib/yamagi-quake2/q2ded
if [ -x "$Q2DED" ]; then
    echo "q2ded: $Q2DED is installed"
    exit 0
fi
if [ "$(id -u)" != 0 ]; then
    echo "error: make q2ded installs a Debian package: run it as root" >&2
    exit 2
fi
. /etc/os-release
SUITE=${VERSION_CODENAME:?no VERSION_CODENAME in /etc/os-release}
# The archive: the first non-security Debian URI of the configured sources.
URI=$(cat /etc/apt/sources.list.d/*.sources 2>/dev/null | sed -n 's/^URIs:[[:space:]]*//p' \
      | tr ' ' '\n' | grep -v security | grep debian | head -n 1 || true)
if [ -z "$URI" ]; then
    URI=$(sed -n 's/^deb[[:space:]]\+\(\[[^]]*\][[:space:]]\+\)\?\([^[:space:]]*debian[^[:space:]]*\).*/\2/p' \
          /etc/apt/sources.list 2>/dev/null | grep -v security | head -n 1 || true)
fi
URI=${URI:-http://deb.debian.org/debian}
cat > /etc/apt/sources.list.d/q2imitate-contrib.sources <<SRC
# Added by q2imitate's \`make q2ded\`: contrib (main is configured already) holds yamagi-quake2-core.
Types: deb
URIs: $URI
Suites: $SUITE
Components: contrib
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
apt-get update -qq
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends yamagi-quake2-core
test -x "$Q2DED"
echo "q2ded: installed $Q2DED"
