"""VGG Image Annotator (VIA) files: reading every flavour (via.py), rasterising regions (raster.py),
writing VIA 2 projects (write.py)."""
