"""2D frictional-disk DEM on jax-md. Under construction."""
