"""Results: the Parquet schema, the chunked atomic writer, and summary statistics."""
