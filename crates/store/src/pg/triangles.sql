-- Written only when asked (`cdp build --pg-triangle-views`, docs/POSTGIS.md): for GIS
-- clients, every triangle once, with its lifetime, as a POLYGON Z (its three corners,
-- counter-clockwise, and the first again), read by the level views `level_K_triangles`.
CREATE TABLE {s}.triangles(
    id          bigint PRIMARY KEY,
    first_level integer NOT NULL,
    last_level  integer NOT NULL,
    geom        geometry(PolygonZ, {srid}) NOT NULL
);
