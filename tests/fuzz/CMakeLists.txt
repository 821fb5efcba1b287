# The fuzz targets (written next).
