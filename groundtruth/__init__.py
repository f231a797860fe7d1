"""Ground truth for captured light fields (``lfsynth.groundtruth``): scan registration and GT rendering."""
