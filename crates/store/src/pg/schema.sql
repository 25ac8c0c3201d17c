-- A cdp pyramid in PostgreSQL (docs/POSTGIS.md): the tables of the SQLite file
-- (docs/FORMAT.md, format 3) with the same rows and blobs, in one schema per version of a
-- pyramid, `cdp_NAME_VERSION`; the catalog cdp.pyramids says which version is live.
-- {s} is the version's schema, {srid} the SRID of the pyramid's CRS (0 if unknown).

CREATE SCHEMA {s};

CREATE TABLE {s}.meta(
    key   text PRIMARY KEY,
    value text
);

CREATE TABLE {s}.point_chunks(
    first_id bigint PRIMARY KEY,
    count    integer NOT NULL,
    data     bytea NOT NULL
);

-- The blocks with their exact xy box (the R*Tree entry of the file), indexed by GiST
-- over the box and the lifetime below.
CREATE TABLE {s}.triangle_blocks(
    first_id    bigint PRIMARY KEY,
    count       integer NOT NULL,
    first_level integer NOT NULL,
    last_level  integer NOT NULL,
    min_x double precision NOT NULL, min_y double precision NOT NULL,
    max_x double precision NOT NULL, max_y double precision NOT NULL,
    mesh        bytea NOT NULL,
    children    bytea
);
-- A window reads the mesh of each block it meets: kept in the row (MAIN: not out of line
-- unless the row would not fit a page), and the rows let grow to a page before the
-- toaster moves anything out; the children, read only by the checks and the tree walks,
-- go out of line (EXTERNAL). Neither is compressed by the server: both blobs are zstd
-- frames already (docs/POSTGIS.md, "Storage of the blobs").
ALTER TABLE {s}.triangle_blocks
    ALTER COLUMN mesh SET STORAGE MAIN,
    ALTER COLUMN children SET STORAGE EXTERNAL,
    SET (toast_tuple_target = 8160);

CREATE TABLE {s}.edges(
    id          bigint PRIMARY KEY,
    a           bigint NOT NULL,
    b           bigint NOT NULL,
    kind        text NOT NULL CHECK (kind IN ('real', 'generalized')),
    first_level integer NOT NULL,
    last_level  integer NOT NULL,
    line_ids    text NOT NULL,
    path        text NOT NULL,
    ax double precision NOT NULL, ay double precision NOT NULL, az double precision NOT NULL,
    bx double precision NOT NULL, by double precision NOT NULL, bz double precision NOT NULL,
    geom        geometry(LineStringZ, {srid}) NOT NULL
);

CREATE TABLE {s}.segments(
    id      bigint PRIMARY KEY,
    a       bigint NOT NULL,
    b       bigint NOT NULL,
    line_id bigint NOT NULL
);

CREATE TABLE {s}.footprint(
    line_id bigint NOT NULL,
    seq     integer NOT NULL,
    point   bigint NOT NULL,
    PRIMARY KEY (line_id, seq)
);
