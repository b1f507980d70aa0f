"""Configuration: the scenario file and the schema every TOML table is checked against."""
