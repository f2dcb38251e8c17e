"""The batch job: pipeline, Parquet and MCAP writers, and the drive report."""
