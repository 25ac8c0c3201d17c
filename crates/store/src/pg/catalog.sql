-- The catalog of the cdp pyramids of a database (docs/POSTGIS.md): which schema holds the
-- live version of each. Made by the first `cdp build ... -o postgresql://...`.
CREATE SCHEMA IF NOT EXISTS cdp;
CREATE SEQUENCE IF NOT EXISTS cdp.versions;
CREATE TABLE IF NOT EXISTS cdp.pyramids(
    name       text PRIMARY KEY,
    schema     text NOT NULL UNIQUE,
    created_at timestamptz NOT NULL
);
