-- Schema version 2: reviewer roles for blind double review, the data root of the database,
-- and the file mark (PRAGMA application_id) that tells our databases from other SQLite files.

-- Admins read every pass of every item (and the whole audit log); annotators only what
-- blind double review allows (server::api).
ALTER TABLE annotators ADD COLUMN admin INTEGER NOT NULL DEFAULT 0;

-- One row per setting; `data_root` is the canonical data root every split was screened from.
CREATE TABLE settings (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);

PRAGMA application_id = 1178878273;  -- 0x46444141, "FDAA": FocusDrive annotation
