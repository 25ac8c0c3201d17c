-- cdp pyramid file, format version 3. See docs/FORMAT.md (the blobs' encoding is there).
-- Ids are 0-based and dense. Triangles are stored in blocks: runs of consecutive ids of
-- one lifetime; points in chunks of consecutive ids.

CREATE TABLE meta(
    key   TEXT PRIMARY KEY NOT NULL,
    value TEXT
);

-- All data points, vertices or not: points first_id .. first_id + count - 1, with their
-- coordinates and first levels, in one zstd-compressed blob.
CREATE TABLE point_chunks(
    first_id INTEGER PRIMARY KEY,
    count    INTEGER NOT NULL,
    data     BLOB NOT NULL
);

-- Triangles first_id .. first_id + count - 1, all with the lifetime
-- [first_level, last_level]: mesh holds their vertices (ids and coordinates) and corners,
-- children their links to the next level (NULL if none has children).
CREATE TABLE triangle_blocks(
    first_id    INTEGER PRIMARY KEY,
    count       INTEGER NOT NULL,
    first_level INTEGER NOT NULL,
    last_level  INTEGER NOT NULL,
    mesh        BLOB NOT NULL,
    children    BLOB
);

-- One entry per triangle block (id = first_id): the xy box of its vertices, and its
-- lifetime on the level axis. 32-bit floats rounded outward: a superset filter.
CREATE VIRTUAL TABLE triangle_blocks_rtree USING rtree(
    id, min_x, max_x, min_y, max_y, min_level, max_level
);

-- Constraint edges with their lifetimes and the coordinates of their end points. line_ids:
-- JSON array of breakline ids. path: for a generalized edge, JSON array of the breakline
-- vertices (point ids) it stands for, strictly between a and b; [] for a real edge.
CREATE TABLE edges(
    id          INTEGER PRIMARY KEY,
    a           INTEGER NOT NULL,
    b           INTEGER NOT NULL,
    kind        TEXT NOT NULL CHECK (kind IN ('real', 'generalized')),
    first_level INTEGER NOT NULL,
    last_level  INTEGER NOT NULL,
    line_ids    TEXT NOT NULL,
    path        TEXT NOT NULL DEFAULT '[]',
    ax REAL NOT NULL, ay REAL NOT NULL, az REAL NOT NULL,
    bx REAL NOT NULL, by REAL NOT NULL, bz REAL NOT NULL
);

-- One entry per edge (same id): its xy box and lifetime, as for the triangle blocks.
CREATE VIRTUAL TABLE edges_rtree USING rtree(
    id, min_x, max_x, min_y, max_y, min_level, max_level
);

-- The breakline segments L (after splitting at points of S and at crossings), all of them,
-- whether or not their end points ever become vertices. line_id: the breakline's id.
CREATE TABLE segments(
    id      INTEGER PRIMARY KEY,
    a       INTEGER NOT NULL,
    b       INTEGER NOT NULL,
    line_id INTEGER NOT NULL
);

-- The footprint (format 3): the rings that bound the surface of every level, one row per
-- ring vertex, in order (seq from 0; the ring closes from the last back to the first), the
-- surface on the left. line_id: the ring's segments in `segments`. Empty: the surface is the
-- convex hull of the points.
CREATE TABLE footprint(
    line_id INTEGER NOT NULL,
    seq     INTEGER NOT NULL,
    point   INTEGER NOT NULL,
    PRIMARY KEY (line_id, seq)
) WITHOUT ROWID;
