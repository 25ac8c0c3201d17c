-- cdp pyramid file, format version 1. See docs/FORMAT.md.
-- Ids are 0-based and dense: point i is row id i, triangle t is row id t, edge e is row id e,
-- segment s is row id s.

CREATE TABLE meta(
    key   TEXT PRIMARY KEY NOT NULL,
    value TEXT
);

-- All data points, vertices or not. first_level: the first level the point is a vertex
-- of (it stays one on every finer level); NULL if it is never a vertex.
CREATE TABLE points(
    id          INTEGER PRIMARY KEY,
    x           REAL NOT NULL,
    y           REAL NOT NULL,
    z           REAL NOT NULL,
    first_level INTEGER
);

-- Each triangle once, for all the levels it lives through: it belongs to level k iff
-- first_level <= k <= last_level. a, b, c: point ids, counter-clockwise.
CREATE TABLE triangles(
    id          INTEGER PRIMARY KEY,
    a           INTEGER NOT NULL REFERENCES points(id),
    b           INTEGER NOT NULL REFERENCES points(id),
    c           INTEGER NOT NULL REFERENCES points(id),
    first_level INTEGER NOT NULL,
    last_level  INTEGER NOT NULL
);

-- One entry per triangle (same id): its xy box over its 3 vertices, and its lifetime on
-- the level axis. Stored as 32-bit floats rounded outward: a superset filter.
CREATE VIRTUAL TABLE triangles_rtree USING rtree(
    id, min_x, max_x, min_y, max_y, min_level, max_level
);

-- Constraint edges with their lifetimes. line_ids: JSON array of breakline ids. path: for a
-- generalized edge, JSON array of the breakline vertices (point ids) it stands for, strictly
-- between a and b; [] for a real edge.
CREATE TABLE edges(
    id          INTEGER PRIMARY KEY,
    a           INTEGER NOT NULL REFERENCES points(id),
    b           INTEGER NOT NULL REFERENCES points(id),
    kind        TEXT NOT NULL CHECK (kind IN ('real', 'generalized')),
    first_level INTEGER NOT NULL,
    last_level  INTEGER NOT NULL,
    line_ids    TEXT NOT NULL,
    path        TEXT NOT NULL DEFAULT '[]'
);

CREATE VIRTUAL TABLE edges_rtree USING rtree(
    id, min_x, max_x, min_y, max_y, min_level, max_level
);

-- Conceptual links: parent (replaced after level parent.last_level) overlaps child (born
-- at level parent.last_level + 1).
CREATE TABLE links(
    parent INTEGER NOT NULL REFERENCES triangles(id),
    child  INTEGER NOT NULL REFERENCES triangles(id),
    PRIMARY KEY (parent, child)
) WITHOUT ROWID;

-- The breakline segments L (after splitting at points of S and at crossings), all of them,
-- whether or not their end points ever become vertices. line_id: the breakline's id.
CREATE TABLE segments(
    id      INTEGER PRIMARY KEY,
    a       INTEGER NOT NULL REFERENCES points(id),
    b       INTEGER NOT NULL REFERENCES points(id),
    line_id INTEGER NOT NULL
);
