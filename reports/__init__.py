"""The outputs of a drive, each usable on its own: ``frames.parquet`` (schema, writer, reader),
``annotated.mcap`` (messages, writer), ``run.json`` and the drive report (its data, plots and page).

File names are in ``reports.layout``; ``DriveOutputs`` writes both per-frame files from ``FrameRecord``s
on a writer thread; ``build_report(out_dir)`` rebuilds the report from the files alone. Nothing here
knows about the batch job that produces them (``job/``).
"""
