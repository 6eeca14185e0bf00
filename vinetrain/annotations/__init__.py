"""VGG Image Annotator (VIA) files: reading every flavour (via.py), rasterising regions (raster.py), writing (write.py)."""
