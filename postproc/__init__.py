"""Post-processing of the networks' masks: binarise, clear the top, remove small blobs, sort lane lines."""
