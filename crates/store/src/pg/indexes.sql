-- The indexes of a version schema {s}, made once its rows are in (docs/POSTGIS.md).
-- The window queries: a GiST index over each block's (each edge's) exact xy box and its
-- lifetime as a range, the queries' `&&` and `@>` on the same expressions.
CREATE INDEX triangle_blocks_window ON {s}.triangle_blocks
    USING gist (box(point(min_x, min_y), point(max_x, max_y)), int4range(first_level, last_level, '[]'));
CREATE INDEX edges_window ON {s}.edges
    USING gist (box(point(ax, ay), point(bx, by)), int4range(first_level, last_level, '[]'));
-- GIS clients' windows on the level views.
CREATE INDEX edges_geom ON {s}.edges USING gist (geom);
ANALYZE {s}.point_chunks, {s}.triangle_blocks, {s}.edges, {s}.segments, {s}.footprint;
