"""The beam for other pipelines: b_lm, beam maps and an instrument-database record."""
