-- Schema version 3: up to K reviewed foci per item. The first stays in the columns of
-- version 1 (candidate_id, cell, category, description); the further ones, in order, are a
-- JSON array of {"candidate_id"?, "cell", "category", "description"} (store::review).
-- Older items read as holding no further focus.
ALTER TABLE items ADD COLUMN extra_foci TEXT NOT NULL DEFAULT '[]';
