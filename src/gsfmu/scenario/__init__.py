"""Scenario files: the TOML schema reader, the scenario, the plant table, the gain-table envelope."""
