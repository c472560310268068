"""Build scripts: turn fmu_src/ into .fmu files."""
