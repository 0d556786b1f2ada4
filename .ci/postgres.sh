#!/usr/bin/env bash
# The office's PostgreSQL tests against a real server: Debian's postgresql, one cluster on
# loopback (Debian's default listen_addresses = 'localhost'), a database with PostGIS and
# the three roles docs/scale.md names — the owner migrates, the office's role writes, a reader reads.
# Then the ignored tests that need it. Usage: .ci/postgres.sh
set -euo pipefail
cd "$(dirname "$0")/.."

if ! ls /usr/lib/postgresql/*/bin/postgres >/dev/null 2>&1; then
    apt-get update -qq && apt-get install -y -qq postgresql >/dev/null
fi
ver=$(ls /usr/lib/postgresql | sort -n | tail -1)
# PostGIS: the sections' centrelines are geometry (schema version 4).
if [ ! -f "/usr/share/postgresql/$ver/extension/postgis.control" ]; then
    apt-get update -qq && apt-get install -y -qq "postgresql-$ver-postgis-3" >/dev/null
fi
if ! pg_lsclusters -h | awk '{print $1" "$2}' | grep -qx "$ver main"; then
    pg_createcluster "$ver" main >/dev/null
fi
port=$(pg_lsclusters -h | awk -v v="$ver" '$1==v && $2=="main" {print $3}')
if ! pg_isready -q -h 127.0.0.1 -p "$port"; then
    pg_ctlcluster "$ver" main start
fi
for _ in $(seq 1 60); do
    pg_isready -q -h 127.0.0.1 -p "$port" && break
    sleep 1
done
pg_isready -h 127.0.0.1 -p "$port"

pw="ci-$(date +%s)-$$"
su postgres -c "psql -q -v ON_ERROR_STOP=1 -p $port" <<SQL
DROP DATABASE IF EXISTS cutmap_test;
DROP DATABASE IF EXISTS cutmap_test_nogis;
DROP ROLE IF EXISTS cutmap_owner;
DROP ROLE IF EXISTS cutmap_office;
DROP ROLE IF EXISTS cutmap_reader;
CREATE ROLE cutmap_owner LOGIN PASSWORD '$pw';
CREATE ROLE cutmap_office LOGIN PASSWORD '$pw';
CREATE ROLE cutmap_reader LOGIN PASSWORD '$pw';
CREATE DATABASE cutmap_test OWNER cutmap_owner;
CREATE DATABASE cutmap_test_nogis OWNER cutmap_owner;
\\c cutmap_test
-- Not a trusted extension: a superuser creates it (docs/scale.md).
CREATE EXTENSION postgis;
SQL
export CUTMAP_TEST_PG_OWNER="postgres://cutmap_owner:$pw@127.0.0.1:$port/cutmap_test"
export CUTMAP_TEST_PG_WRITER="postgres://cutmap_office:$pw@127.0.0.1:$port/cutmap_test"
export CUTMAP_TEST_PG_READER="postgres://cutmap_reader:$pw@127.0.0.1:$port/cutmap_test"
# A database without PostGIS: migrating it is refused, and says who must do what.
export CUTMAP_TEST_PG_NOGIS="postgres://cutmap_owner:$pw@127.0.0.1:$port/cutmap_test_nogis"
# --workspace: the same features as the test step, so nothing is built again.
cargo test --workspace --test store --test site -- --ignored --test-threads 1
