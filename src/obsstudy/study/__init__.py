"""The study: configuration -> grid -> simulation jobs -> Parquet, and the
entry points the workflow's rules call."""
