-- Issue 9: an ontology upload may carry experience across a change of class
-- IRIs (an explicit map or the document's owl:equivalentClass axioms); the
-- same table as SQLite's 0004_iri_mappings.sql.
--
-- The upload rewrites what the selection path reads (active models' object
-- class, pair counts, P_t states) in its own transaction; selections and
-- outcomes are history and keep the IRIs they were recorded with. This
-- table records each mapping an upload applied, so that history can still
-- be read against the version it led to, and so that the rewrite can be
-- done by joins on the stored rows instead of a map held in memory.
--
-- One row per old IRI per upload: a map is a function (each old IRI has one
-- new IRI). Rows are written only by the upload that created the version.
CREATE TABLE iri_mappings (
    ontology_id BIGINT NOT NULL REFERENCES ontologies (id),
    old_iri     TEXT   NOT NULL CHECK (length(old_iri) > 0),
    new_iri     TEXT   NOT NULL CHECK (length(new_iri) > 0),
    -- 'map' (the request's JSON map) or 'equivalent_class' (the document).
    origin      TEXT   NOT NULL CHECK (origin IN ('map', 'equivalent_class')),
    PRIMARY KEY (ontology_id, old_iri),
    -- An IRI that disappears cannot also be where another one goes.
    CHECK (old_iri <> new_iri)
);
