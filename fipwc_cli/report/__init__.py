"""Figures and tables, built from Parquet files only (this package never simulates)."""
