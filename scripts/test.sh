#!/usr/bin/env bash
# The test command of README.md: sets up what the tests need, then runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

# The pydelatin peer (PyPI) for the comparison tests, in .venv.
scripts/setup-python.sh >/dev/null

# Node.js and the Khronos glTF validator (npm gltf-validator, from the lock file) for the
# tests of `cdp extract --format glb|gltf` (crates/cli/tests/gltf.rs).
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  echo "test: installing Node.js and npm" >&2
  export DEBIAN_FRONTEND=noninteractive
  as_root apt-get update -qq
  as_root apt-get install -y -qq nodejs npm >/dev/null
fi
validator=crates/cli/tests/gltf-validator
if [ ! -f "$validator/node_modules/gltf-validator/package.json" ]; then
  echo "test: installing gltf-validator into $validator" >&2
  npm ci --prefix "$validator" --no-audit --no-fund --loglevel=error
fi

# GDAL (Debian gdal-bin: ogrinfo, ogr2ogr; python3-gdal: validate_gpkg) for the tests of
# `cdp extract --format gpkg` (crates/cli/tests/gpkg.rs).
if ! command -v ogrinfo >/dev/null || ! /usr/bin/python3 -c "import osgeo_utils.samples.validate_gpkg" 2>/dev/null; then
  echo "test: installing Debian's gdal-bin and python3-gdal" >&2
  export DEBIAN_FRONTEND=noninteractive
  as_root apt-get update -qq
  as_root apt-get install -y -qq gdal-bin python3-gdal >/dev/null
fi

# PROJ's cs2cs (Debian proj-bin): the independent reprojection of the Cesium terrain test
# (crates/cli/tests/terrain.rs).
if ! command -v cs2cs >/dev/null; then
  echo "test: installing Debian's proj-bin" >&2
  export DEBIAN_FRONTEND=noninteractive
  as_root apt-get update -qq
  as_root apt-get install -y -qq proj-bin >/dev/null
fi

# A throwaway PostgreSQL + PostGIS cluster for the PostgreSQL tests (CDP_TEST_PG_URL),
# installed from Debian's packages if missing, removed when the tests end.
exec scripts/with-pg.sh cargo test --workspace --release "$@"
