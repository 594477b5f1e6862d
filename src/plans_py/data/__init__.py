"""Dataset generation, the demo2program HDF5 layout, and training arrays."""
