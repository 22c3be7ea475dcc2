"""File formats: JSON/YAML with located errors, sessions, robot pose files, results."""
