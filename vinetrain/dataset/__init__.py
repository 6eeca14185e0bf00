"""224x224 data sets: build them from image/mask folders (build.py), read them back (layout.py, segmentation.py)."""
