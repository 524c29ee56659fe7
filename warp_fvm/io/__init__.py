"""Files in and out: scene files and their schema, mesh files, series.csv, USD stages, VTU series,
checkpoints, run folders, pictures."""
