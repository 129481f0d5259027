"""Demonstration data: the HDF5 demo format (writer, reader, checks) and dataset statistics."""
