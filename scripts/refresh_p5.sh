#!/usr/bin/env bash
# Refresh the vendored p5.js of the live web view from the npm registry.
#
#   scripts/refresh_p5.sh            # the pinned version below
#   scripts/refresh_p5.sh 1.11.14    # another 1.x release (then update P5_VERSION below
#                                    # and P5_VERSION in src/worminator/viz/__init__.py)
#
# Writes src/worminator/viz/static/vendor/{p5.min.js,p5.LICENSE.txt,p5.VERSION}.
# Stays on p5 1.x: 2.x fetches translations from a CDN at run time, and the page must make
# no outside request. Needs npm (which checks the tarball against the registry's integrity
# hash); nothing is fetched at run time.
set -euo pipefail

P5_VERSION_PINNED="1.11.13"
VERSION="${1:-$P5_VERSION_PINNED}"

case "$VERSION" in
  1.*) ;;
  *) echo "refresh_p5.sh: p5 $VERSION is not 1.x; 2.x asks a CDN for translations" >&2; exit 2 ;;
esac

here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dest="$here/src/worminator/viz/static/vendor"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

cd "$work"
expected="$(npm view "p5@$VERSION" dist.integrity)"
tarball="$(npm pack "p5@$VERSION" --silent)"
actual="sha512-$(openssl dgst -sha512 -binary "$tarball" | base64 -w0)"
if [ "$expected" != "$actual" ]; then
  echo "refresh_p5.sh: integrity mismatch for p5@$VERSION ($actual != $expected)" >&2
  exit 1
fi
tar -xzf "$tarball" package/lib/p5.min.js package/license.txt package/package.json

license="$(node -e 'console.log(require("./package/package.json").license)')"
if [ "$license" != "LGPL-2.1" ]; then
  echo "refresh_p5.sh: p5@$VERSION declares licence $license, expected LGPL-2.1; check before vendoring" >&2
  exit 1
fi

mkdir -p "$dest"
cp package/lib/p5.min.js "$dest/p5.min.js"
{
  echo "p5.js $VERSION (https://p5js.org, https://github.com/processing/p5.js)"
  echo "Vendored unmodified from the npm package p5@$VERSION ($expected)."
  echo "Licence: GNU Lesser General Public License v2.1, reproduced below."
  echo
  cat package/license.txt
} > "$dest/p5.LICENSE.txt"
echo "$VERSION" > "$dest/p5.VERSION"
echo "vendored p5.js $VERSION into $dest"
